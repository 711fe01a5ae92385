//! A general Levenberg–Marquardt solver (formula 5) over a problem trait.
