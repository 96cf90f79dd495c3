//! regalloc: to be written.
