//! dag: to be written.
