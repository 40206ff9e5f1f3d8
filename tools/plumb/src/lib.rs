//! plumb CLI
