//! The built-in simulator: scene description, pile renderer, vessel attitude
