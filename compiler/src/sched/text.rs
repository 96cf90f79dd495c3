//! The schedule text form: to be written.
