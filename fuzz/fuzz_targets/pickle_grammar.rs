#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| grouprec_fuzz::pickle::grammar(data));
