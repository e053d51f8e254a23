//! Catalogues of any text: a catalogue or every problem with its line, never a panic.
#![no_main]
use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        let _ = ascdams::catalogue::Catalogue::parse(Path::new("/nonexistent/catalogue.toml"), text);
    }
});
