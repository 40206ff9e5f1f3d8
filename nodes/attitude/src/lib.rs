//! Attitude acquisition node
