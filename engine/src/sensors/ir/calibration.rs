//! Calibration of the IR receivers, thesis §5.1.2.4 Algorithm 1 (L5943–6332).
