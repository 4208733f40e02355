//! candump placeholder
