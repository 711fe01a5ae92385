//! Key points and descriptors (METHOD 2.2–2.4).
