//! The match visualisation of METHOD 2.5: both frames side by side, key points, match lines.
