//! Axis extraction node: one per camera, reads frames in place
