//! Trajectories of any bytes, in each of the three forms (chosen by the first byte):
//! LIO-SAM PCD, CSV `time,x,y,z` and TUM.
#![no_main]
use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let Some((&form, rest)) = data.split_first() else { return };
    let name = ["fuzz.pcd", "fuzz.csv", "fuzz.txt"][form as usize % 3];
    let _ = ascdams::io::trajectory::parse_trajectory(Path::new(name), rest);
});
