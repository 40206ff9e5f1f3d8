//! Output publish node: JSONL, summary, human lines
