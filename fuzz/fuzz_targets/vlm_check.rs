//! `vlm-check` must never panic, whatever bytes a model returns.
#![no_main]

use libfuzzer_sys::fuzz_target;
use vlamotor::check::vlm::{VlmOptions, vlm_check};
use vlamotor::skills::Registry;

fuzz_target!(|data: &[u8]| {
    thread_local! {
        static REGISTRY: Registry = Registry::builtin();
    }
    let text = String::from_utf8_lossy(data);
    REGISTRY.with(|registry| {
        let verdict = vlm_check(&text, registry, &VlmOptions::default());
        let _ = verdict.report.to_json(None);
    });
});
