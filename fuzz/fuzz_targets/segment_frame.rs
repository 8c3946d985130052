//! A rollout frame as the learner receives it: any header (magic, wire version and run tag
//! right, so the fuzzer reaches the checks behind them) and any payload. `decode` must
//! answer every input with a frame or an error, and a segment it accepts must encode back
//! to the same segment.
#![no_main]

use libfuzzer_sys::fuzz_target;
use praxis_proto::WIRE_VERSION;
use praxis_proto::frame::{self, Expect, Frame, SEGMENT_MAGIC, SegmentHeader, SegmentLayout};

const TAG: u64 = 0x5eed;

fn u16_at(d: &[u8], i: usize) -> u16 {
    u16::from_le_bytes([d[i], d[i + 1]])
}
fn u32_at(d: &[u8], i: usize) -> u32 {
    u32::from_le_bytes([d[i], d[i + 1], d[i + 2], d[i + 3]])
}
fn u64_at(d: &[u8], i: usize) -> u64 {
    u64::from_le_bytes(d[i..i + 8].try_into().unwrap())
}

fuzz_target!(|data: &[u8]| {
    if data.len() < 40 {
        return;
    }
    let (head, payload) = data.split_at(40);
    let header = SegmentHeader {
        magic: SEGMENT_MAGIC,
        wire_version: WIRE_VERSION,
        flags: u16_at(head, 0),
        run_tag: TAG,
        policy_version: u64_at(head, 2),
        episode_id: u64_at(head, 10),
        actor_id: u32_at(head, 18) % 8,
        env_id: u32_at(head, 22),
        segment_index: u32_at(head, 26),
        steps: u32_at(head, 30) % 64,
        obs_dim: u16_at(head, 34) % 8,
        act_dim: u16_at(head, 36) % 4,
        aux_dim: u16_at(head, 38) % 4,
        reserved: 0,
    };
    let layout = SegmentLayout { obs_dim: 3, act_dim: 2, aux_dim: (head[38] % 3) as usize };
    let expect = Expect { run_tag: TAG, layout, max_steps: 16, max_actors: 4, max_state_bytes: 64 };
    if let Ok(Frame::Segment(segment)) = frame::decode(&header, payload, &expect) {
        let mut out = Vec::new();
        let again = frame::encode_segment(&segment, TAG, layout, &mut out);
        assert_eq!(frame::decode(&again, &out, &expect), Ok(Frame::Segment(segment)), "an accepted segment round-trips");
    }
});
