//! sched: to be written.
