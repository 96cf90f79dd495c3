//! scalarise: to be written.
