//! Arbitrary bytes into the BVH parser; anything that parses must also survive FK and a
//! write/read round trip.
#![no_main]

use bodyhand_motion::bvh::{Bvh, Fk};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(bvh) = Bvh::parse(data) {
        let mut fk = Fk::new(&bvh);
        for f in 0..bvh.num_frames().min(4) {
            fk.frame(f);
        }
        let text = bvh.to_bvh_string();
        Bvh::parse(text.as_bytes()).expect("written BVH reads back");
    }
});
