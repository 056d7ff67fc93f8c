//! experiments library
