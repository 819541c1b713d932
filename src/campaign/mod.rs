//! Test campaigns: policies acting in closed loop on scenes, episode by episode.

pub mod episode;
pub mod expert;
