use bodyhand_motion::synth::{synthesize_clip, Regime};
#[test]
fn write() {
    for (r, n) in [(Regime::Manipulation, "manip"), (Regime::CloseBimanual, "bimanual")] {
        let clip = synthesize_clip(r, 20.0, 7).unwrap();
        std::fs::write(format!("/tmp/hands_{n}.bvh"), clip.to_bvh().unwrap().to_bvh_string()).unwrap();
    }
}
