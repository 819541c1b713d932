//! Exporting what runs produced: MCAP recordings of runs, and training datasets (LeRobot
//! v3.0, RLDS, JSONL) written from one in-memory episode form ([`dataset`]).

pub mod dataset;
pub mod lerobot;
pub mod mcap;
