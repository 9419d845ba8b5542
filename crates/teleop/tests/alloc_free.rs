//! The per-tick path allocates nothing: decoding, conversion, buffering, the link
//! monitor, safety and the command encoding, and a whole runtime tick with its UDP
//! receive and the tag checks of a keyed link. Counted with a global allocator that counts on this test's thread only.

use bodyhand_motion::canonical::HumanFrame;
use bodyhand_motion::synth::{synthesize_clip, Regime};
use bodyhand_robot::Robot;
use bodyhand_teleop::command_stream::CommandOut;
use bodyhand_teleop::config::TeleopConfig;
use bodyhand_teleop::convert::CanonicalToXr;
use bodyhand_teleop::protocol::{encode_into, XrPacket, MAX_PACKET_BYTES};
use bodyhand_teleop::runtime::{CommandSink, CommandSource, Runtime};
use bodyhand_teleop::safety::SafetyFilter;
use bodyhand_teleop::{Authentication, CommandSender, LinkKey, CONTROL_DT};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::net::UdpSocket;
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;
static ALLOCS: AtomicUsize = AtomicUsize::new(0);
thread_local! {
    static COUNT_HERE: Cell<bool> = const { Cell::new(false) };
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        if COUNT_HERE.with(|c| c.get()) {
            ALLOCS.fetch_add(1, Ordering::Relaxed);
        }
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        if COUNT_HERE.with(|c| c.get()) {
            ALLOCS.fetch_add(1, Ordering::Relaxed);
        }
        unsafe { System.realloc(p, l, n) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// The runtime's input side is under test; the command asked for is the hold pose.
struct HoldPose(Vec<f64>);
impl CommandSource for HoldPose {
    fn tick(&mut self, _: &[HumanFrame], _: f64, _state: Option<&bodyhand_plant::control::RobotState>, out: &mut [f64]) {
        out.copy_from_slice(&self.0);
    }
}

struct Both<'a>(&'a mut CommandSender);
impl CommandSink for Both<'_> {
    fn send(&mut self, cmd: &CommandOut<'_>, _reference: Option<&dyn bodyhand_plant::control::ReferenceWindow>) {
        self.0.send(cmd);
    }
}

#[test]
fn runtime_ticks_do_not_allocate() {
    let frames = synthesize_clip(Regime::Locomotion, 4.0, 3).unwrap().canonical_frames();
    let robot = Robot::load(concat!(env!("CARGO_MANIFEST_DIR"), "/../../assets/robots/ao29/ao29.toml")).unwrap();
    let cfg = TeleopConfig::default();
    let safety = SafetyFilter::from_robot(&robot, CONTROL_DT, &cfg.safety).unwrap();
    let mut source = HoldPose(safety.hold_pose().to_vec());
    let key = LinkKey::from_bytes(&[42u8; 32]).unwrap();
    let mut rt = Runtime::bind("127.0.0.1:0".parse().unwrap(), cfg, safety, &frames[0], Authentication::Key(key.clone())).unwrap();
    let to = rt.local_addr().unwrap();
    let out_sock = UdpSocket::bind("127.0.0.1:0").unwrap();
    let names: Vec<String> = robot.body_joints.iter().chain(&robot.hand_joints).map(|j| j.name.clone()).collect();
    let mut sender = CommandSender::new(out_sock.local_addr().unwrap(), &names, Some(key.clone())).unwrap();
    let tx = UdpSocket::bind("127.0.0.1:0").unwrap();
    let conv = CanonicalToXr::new();
    let mut packet = XrPacket::default();
    let mut bytes = vec![0u8; MAX_PACKET_BYTES];

    let mut counted_ticks = 0;
    for (k, f) in frames.iter().enumerate().step_by(2).take(400) {
        conv.convert(f, k as u32, k as f64 / 120.0, &mut packet);
        let n = encode_into(&packet, Some(&key), &mut bytes);
        tx.send_to(&bytes[..n], to).unwrap();
        if k % 7 == 0 {
            tx.send_to(&bytes[..n - 3], to).unwrap(); // malformed
        }
        if k % 5 == 0 {
            let mut forged = bytes[..n].to_vec();
            forged[n - 1] ^= 1;
            forged[8..12].copy_from_slice(&(k as u32 + 7).to_le_bytes());
            tx.send_to(&forged, to).unwrap(); // a wrong tag
        }
        // Let the first ticks warm up (the command buffer grows once).
        let warm = k > 40;
        COUNT_HERE.with(|c| c.set(warm));
        rt.tick(&mut source, &mut Both(&mut sender));
        for _ in 0..3 {
            rt.tick(&mut source, &mut Both(&mut sender)); // ticks without packets too
        }
        COUNT_HERE.with(|c| c.set(false));
        if warm {
            counted_ticks += 4;
        }
    }
    let r = rt.report();
    assert!(r.packets_accepted > 200 && r.packets_malformed > 0 && r.rejected.bad_mac > 0, "{r:?}");
    assert!(counted_ticks > 700);
    assert_eq!(ALLOCS.load(Ordering::Relaxed), 0, "allocations during {counted_ticks} ticks");
}
