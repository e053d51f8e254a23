//! PCD of any bytes: a header and data that parse, or an error naming the file;
//! never a panic, a hang or an allocation the data cannot back.
#![no_main]
use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let p = Path::new("fuzz.pcd");
    if let Ok(pcd) = ascdams::io::pcd::parse_pcd(p, data) {
        // what parses also turns into a cloud or a clear error
        let _ = pcd.to_cloud(p);
    }
});
