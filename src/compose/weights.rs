//! Mean intensities (formulas 17, 18), the offset gamma (2.9) and the weights alpha, beta (2.10).
