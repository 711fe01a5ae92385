//! Hamming matching.
