//! Camera capture node: writes frames in place into shared memory
