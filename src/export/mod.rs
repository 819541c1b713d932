//! Exporting what runs produced: MCAP recordings now; training datasets (LeRobot, RLDS,
//! JSONL) come with the export issue.

pub mod mcap;
