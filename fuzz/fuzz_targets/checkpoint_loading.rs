#![no_main]
//! Checkpoint parsing: an error, or parameters that match the described layout and are finite.
use libfuzzer_sys::fuzz_target;
use meshformer::checkpoint::parse;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    if let Ok(ck) = parse(Path::new("fuzz.safetensors"), data) {
        assert_eq!(ck.params.len(), ck.model.parameter_count());
        assert!(ck.params.iter().all(|v| v.is_finite()));
    }
});
