//! Density-aware selection removes mirrored copies and low-dynamic near-duplicates
//! before anything else, and reports coverage.

use bodyhand_curate::select::{select, Candidate, SelectConfig, Target};

fn lcg(state: &mut u64) -> f64 {
    *state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
    (*state >> 11) as f64 / (1u64 << 53) as f64
}

#[test]
fn mirrors_and_low_dynamic_near_duplicates_go_first() {
    let d = 16;
    let groups: Vec<usize> = (0..d).map(|k| k % 8).collect();
    let mut s = 7u64;
    let mut cands: Vec<Candidate> = (0..12)
        .map(|_| Candidate { hours: 0.01, mirrored: false, dynamic: 1.0 + lcg(&mut s), values: (0..d).map(|_| lcg(&mut s)).collect() })
        .collect();
    // mirrored copies of clips 0 and 1 (symmetric descriptors only slightly changed)
    for src in [0, 1] {
        let mut c = cands[src].clone();
        c.mirrored = true;
        c.values[3] += 0.01;
        cands.push(c);
    }
    // low-dynamic near-duplicates of clips 2 and 3
    for src in [2, 3] {
        let mut c = cands[src].clone();
        c.dynamic = cands[src].dynamic * 0.9;
        c.values.iter_mut().for_each(|v| *v += 1e-4);
        cands.push(c);
    }
    let sel = select(&cands, &groups, &SelectConfig::default(), Some(Target::Clips(12)));
    let removed: Vec<usize> = (0..cands.len()).filter(|&i| sel.removed[i].is_some()).collect();
    assert_eq!(removed, vec![12, 13, 14, 15], "{:?}", sel.removed);
    assert_eq!(sel.removed[12].unwrap().0, "mirror");
    assert_eq!(sel.removed[14].unwrap().0, "near_duplicate");
    assert_eq!(sel.non_constant_descriptors, d);
    assert!(sel.coverage_ratio > 0.8 && sel.coverage_ratio <= 1.0 + 1e-9, "{}", sel.coverage_ratio);

    // no target: nothing goes, coverage is exactly 1
    let all = select(&cands, &groups, &SelectConfig::default(), None);
    assert!(all.removed.iter().all(Option::is_none));
    assert_eq!(all.coverage_ratio, 1.0);

    // an hours target stops as soon as it is met
    let h = select(&cands, &groups, &SelectConfig::default(), Some(Target::Hours(0.1)));
    assert_eq!(h.removed.iter().filter(|r| r.is_none()).count(), 10);
}
