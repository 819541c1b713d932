#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| vlamotor_fuzz::records(data));
