//! opt: to be written.
