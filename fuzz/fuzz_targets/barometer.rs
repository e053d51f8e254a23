//! Barometer CSV of any bytes, and the vertical scale from what parses: the windowed
//! medians and gap bridging must not panic on any series.
#![no_main]
use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    if let Ok(b) = ascdams::io::barometer::parse_barometer(Path::new("fuzz.csv"), data) {
        let (t0, t1) = (b.time[0], *b.time.last().unwrap());
        for t in [t0, 0.5 * (t0 + t1), t1, t1 + 30.0] {
            let _ = ascdams::correct::vertical::altitude_at(&b, t, 2.0);
        }
    }
});
