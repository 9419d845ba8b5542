//! SMPL-family parameter files with a generated body model (never a licensed one): joint
//! positions against an independent computation written here (matrices, Rodrigues).

use bodyhand_motion::smpl::{find_body_model, load_smpl_clip, BodyModel, SmplParams, TIP_EXTENSION};
use npyz::WriterBuilder;
use std::path::Path;

type M3 = [[f64; 3]; 3];

fn rodrigues(v: [f64; 3]) -> M3 {
    let th = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    if th < 1e-15 {
        return [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    }
    let k = [v[0] / th, v[1] / th, v[2] / th];
    let kx = [[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]];
    let mut r = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            let kk: f64 = (0..3).map(|m| kx[i][m] * kx[m][j]).sum();
            r[i][j] = if i == j { 1.0 } else { 0.0 } + th.sin() * kx[i][j] + (1.0 - th.cos()) * kk;
        }
    }
    r
}
fn mm(a: &M3, b: &M3) -> M3 {
    let mut r = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            r[i][j] = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    r
}
fn mv(a: &M3, v: [f64; 3]) -> [f64; 3] {
    [0, 1, 2].map(|i| (0..3).map(|k| a[i][k] * v[k]).sum())
}
fn add(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((self.0 >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    }
}

/// A toy model with SMPL-like rest joints: joint j is the mean of 4 vertices around its
/// designed position; 60 filler vertices span the height 0..1.75 m.
struct Toy {
    parents: Vec<i64>,
    v: Vec<[f64; 3]>,
    sd: Vec<f32>, // V x 3 x B, stored as f32 to exercise dtype conversion
    jr: Vec<f64>, // J x V
    nb: usize,
}

fn design(nj: usize) -> (Vec<i64>, Vec<[f64; 3]>) {
    let body: [(i64, [f64; 3]); 22] = [
        (-1, [0.0, 0.9, 0.0]),
        (0, [0.08, 0.82, 0.0]),
        (0, [-0.08, 0.82, 0.0]),
        (0, [0.0, 1.0, 0.0]),
        (1, [0.09, 0.48, 0.0]),
        (2, [-0.09, 0.48, 0.0]),
        (3, [0.0, 1.12, 0.0]),
        (4, [0.09, 0.08, 0.0]),
        (5, [-0.09, 0.08, 0.0]),
        (6, [0.0, 1.18, 0.0]),
        (7, [0.1, 0.02, 0.12]),
        (8, [-0.1, 0.02, 0.12]),
        (9, [0.0, 1.42, 0.0]),
        (9, [0.07, 1.35, 0.0]),
        (9, [-0.07, 1.35, 0.0]),
        (12, [0.0, 1.6, 0.0]),
        (13, [0.18, 1.38, 0.0]),
        (14, [-0.18, 1.38, 0.0]),
        (16, [0.45, 1.38, 0.0]),
        (17, [-0.45, 1.38, 0.0]),
        (18, [0.7, 1.38, 0.0]),
        (19, [-0.7, 1.38, 0.0]),
    ];
    let mut parents: Vec<i64> = body.iter().map(|b| b.0).collect();
    let mut pos: Vec<[f64; 3]> = body.iter().map(|b| b.1).collect();
    if nj == 55 {
        for p in [[0.0, 1.55, 0.05], [0.03, 1.63, 0.07], [-0.03, 1.63, 0.07]] {
            parents.push(15);
            pos.push(p);
        }
    }
    for (side, s) in [(20i64, 1.0), (21, -1.0)] {
        for f in 0..5 {
            for k in 0..3 {
                parents.push(if k == 0 { side } else { pos.len() as i64 - 1 });
                pos.push([s * (0.78 + 0.03 * k as f64), 1.38, 0.04 - 0.02 * f as f64]);
            }
        }
    }
    assert_eq!(pos.len(), nj);
    (parents, pos)
}

fn toy(nj: usize, rng: &mut Lcg) -> Toy {
    let (parents, jpos) = design(nj);
    let nb = 10;
    let mut v = Vec::new();
    for p in &jpos {
        for _ in 0..4 {
            v.push([p[0] + 0.01 * rng.next(), p[1] + 0.01 * rng.next(), p[2] + 0.01 * rng.next()]);
        }
    }
    for k in 0..60 {
        v.push([0.2 * rng.next(), 1.75 * k as f64 / 59.0, 0.1 * rng.next()]);
    }
    let nv = v.len();
    let sd: Vec<f32> = (0..nv * 3 * nb).map(|_| (0.01 * rng.next()) as f32).collect();
    let mut jr = vec![0.0; nj * nv];
    for j in 0..nj {
        let w = [0.1, 0.2, 0.3, 0.4];
        for (k, wk) in w.iter().enumerate() {
            jr[j * nv + j * 4 + k] = *wk;
        }
    }
    Toy { parents, v, sd, jr, nb }
}

/// An `.npz` written as `np.savez` writes one (a zip of `.npy` files), finished on drop.
struct NpzFile(zip::ZipWriter<std::fs::File>);

impl NpzFile {
    fn create(path: &Path) -> NpzFile {
        NpzFile(zip::ZipWriter::new(std::fs::File::create(path).unwrap()))
    }

    fn array<T: npyz::AutoSerialize>(&mut self, name: &str, shape: &[u64], data: impl IntoIterator<Item = T>) {
        self.0.start_file(format!("{name}.npy"), Default::default()).unwrap();
        let mut a = npyz::WriteOptions::<T>::new().default_dtype().shape(shape).writer(&mut self.0).begin_nd().unwrap();
        a.extend(data).unwrap();
        a.finish().unwrap();
    }
}

fn write_f64(w: &mut NpzFile, name: &str, shape: &[u64], data: &[f64]) {
    w.array(name, shape, data.iter().copied());
}

fn write_model(t: &Toy, path: &Path) {
    let nv = t.v.len() as u64;
    let nj = t.parents.len() as u64;
    let mut w = NpzFile::create(path);
    write_f64(&mut w, "v_template", &[nv, 3], &t.v.concat());
    w.array::<f32>("shapedirs", &[nv, 3, t.nb as u64], t.sd.iter().copied());
    write_f64(&mut w, "J_regressor", &[nj, nv], &t.jr);
    let mut kt: Vec<i64> = t.parents.clone();
    kt.extend(0..nj as i64);
    w.array::<i64>("kintree_table", &[2, nj], kt);
}

/// Independent joint positions: shaped rest joints, then chained rotation matrices.
fn expected_joints(t: &Toy, betas: &[f64], pose: &[f64], trans: [f64; 3]) -> (Vec<[f64; 3]>, Vec<M3>, Vec<[f64; 3]>) {
    let nv = t.v.len();
    let nj = t.parents.len();
    let shaped: Vec<[f64; 3]> = (0..nv)
        .map(|v| [0, 1, 2].map(|a| t.v[v][a] + (0..t.nb).map(|b| t.sd[(v * 3 + a) * t.nb + b] as f64 * betas[b]).sum::<f64>()))
        .collect();
    let rest: Vec<[f64; 3]> = (0..nj).map(|j| [0, 1, 2].map(|a| (0..nv).map(|v| t.jr[j * nv + v] * shaped[v][a]).sum())).collect();
    let mut g: Vec<M3> = Vec::new();
    let mut p: Vec<[f64; 3]> = Vec::new();
    for j in 0..nj {
        let r = rodrigues([pose[3 * j], pose[3 * j + 1], pose[3 * j + 2]]);
        if t.parents[j] < 0 {
            g.push(r);
            p.push(add(rest[j], trans));
        } else {
            let q = t.parents[j] as usize;
            let gj = mm(&g[q], &r);
            p.push(add(p[q], mv(&g[q], sub(rest[j], rest[q]))));
            g.push(gj);
        }
    }
    (p, g, rest)
}

fn close(a: [f64; 3], b: [f64; 3], what: &str) {
    let d = sub(a, b);
    assert!(d.iter().map(|x| x * x).sum::<f64>().sqrt() < 1e-9, "{what}: {a:?} vs {b:?}");
}

#[test]
fn amass_file_matches_an_independent_computation() {
    let dir = tempfile::tempdir().unwrap();
    let mut rng = Lcg(42);
    let t = toy(52, &mut rng);
    let model_path = dir.path().join("toy_smplh.npz");
    write_model(&t, &model_path);
    let n = 5;
    let betas: Vec<f64> = (0..16).map(|_| rng.next()).collect(); // more betas than the model has
    let mut poses = vec![0.0; n * 156];
    let mut trans = vec![0.0; n * 3];
    for f in 0..n {
        for k in 0..156 {
            poses[f * 156 + k] = 0.3 * rng.next();
        }
        // AMASS world is Z-up: the root turns the model's +Y onto +Z.
        poses[f * 156] = std::f64::consts::FRAC_PI_2 + 0.1 * rng.next();
        poses[f * 156 + 1] = 0.05 * rng.next();
        // A walk's worth of root motion (the loader refuses a root faster than a sprinter).
        for a in 0..3 {
            trans[f * 3 + a] = 0.005 * f as f64 + 0.01 * rng.next();
        }
    }
    let params_path = dir.path().join("walk_poses.npz");
    {
        let mut w = NpzFile::create(&params_path);
        write_f64(&mut w, "poses", &[n as u64, 156], &poses);
        write_f64(&mut w, "trans", &[n as u64, 3], &trans);
        write_f64(&mut w, "betas", &[16], &betas);
        write_f64(&mut w, "mocap_framerate", &[], &[120.0]);
    }
    let conv = load_smpl_clip(&params_path, &model_path).unwrap();
    assert_eq!(conv.world_up, "+z");
    let clip = conv.clip;
    assert_eq!(clip.fps, 120.0);
    assert_eq!(clip.frames.len(), n);
    assert!(!clip.flags.no_fingers_in_source);
    for f in 0..n {
        let tr = [trans[f * 3], trans[f * 3 + 1], trans[f * 3 + 2]];
        let (p, g, rest) = expected_joints(&t, &betas[..10], &poses[f * 156..(f + 1) * 156], tr);
        for k in 0..22 {
            close(clip.frames[f].body_pos[k], p[k], &format!("frame {f} joint {k}"));
        }
        // Left index: model joints 22..25; MANO keypoints 5..9.
        for s in 0..3 {
            close(clip.frames[f].hands[0].keypoints[5 + s], p[22 + s], "left index joint");
        }
        // Right thumb: model joints 37 + 12.. ; MANO keypoints 1..5, tip extrapolated.
        let th = 37 + 12;
        close(clip.frames[f].hands[1].keypoints[3], p[th + 2], "right thumb IP");
        let tip = add(p[th + 2], mv(&g[th + 2], sub(rest[th + 2], rest[th + 1]).map(|x| x * TIP_EXTENSION)));
        close(clip.frames[f].hands[1].keypoints[4], tip, "right thumb tip");
        close(clip.frames[f].hands[0].keypoints[0], p[20], "left wrist keypoint");
    }
    // Height: the shaped mesh's extent along the model's Y.
    let model = BodyModel::load(&model_path).unwrap();
    assert!((clip.subject_height - model.height(&betas)).abs() < 1e-12);
    assert!(clip.subject_height > 1.6 && clip.subject_height < 1.9);
}

#[test]
fn grab_layout_smplx_y_up_world_is_converted() {
    let dir = tempfile::tempdir().unwrap();
    let mut rng = Lcg(7);
    let t = toy(55, &mut rng);
    let model_path = dir.path().join("toy_smplx.npz");
    write_model(&t, &model_path);
    let n = 3;
    let mut parts: Vec<(&str, usize, Vec<f64>)> =
        vec![("global_orient", 3, vec![]), ("body_pose", 63, vec![]), ("left_hand_pose", 45, vec![]), ("right_hand_pose", 45, vec![])];
    for p in &mut parts {
        p.2 = (0..n * p.1).map(|_| 0.2 * rng.next()).collect();
    }
    let transl: Vec<f64> = (0..n * 3).map(|k| 0.01 * (k / 3) as f64 + 0.01 * rng.next()).collect();
    let params_path = dir.path().join("s1_apple.npz");
    {
        let mut w = NpzFile::create(&params_path);
        for (name, width, data) in &parts {
            write_f64(&mut w, &format!("body.params.{name}"), &[n as u64, *width as u64], data);
        }
        write_f64(&mut w, "body.params.transl", &[n as u64, 3], &transl);
        write_f64(&mut w, "framerate", &[], &[30.0]);
    }
    let params = SmplParams::load(&params_path).unwrap();
    assert_eq!((params.layout, params.joints_per_frame), ("grab", 55));
    let conv = load_smpl_clip(&params_path, &model_path).unwrap();
    assert_eq!(conv.world_up, "+y");
    for f in 0..n {
        let mut pose = vec![0.0; 165];
        pose[0..3].copy_from_slice(&parts[0].2[f * 3..f * 3 + 3]);
        pose[3..66].copy_from_slice(&parts[1].2[f * 63..f * 63 + 63]);
        pose[75..120].copy_from_slice(&parts[2].2[f * 45..f * 45 + 45]);
        pose[120..165].copy_from_slice(&parts[3].2[f * 45..f * 45 + 45]);
        let (p, _, _) = expected_joints(&t, &[0.0; 10], &pose, [transl[f * 3], transl[f * 3 + 1], transl[f * 3 + 2]]);
        // Y-up world, facing +Z: canonical (x, y, z) = (z, x, y).
        let c = |v: [f64; 3]| [v[2], v[0], v[1]];
        for k in 0..22 {
            close(conv.clip.frames[f].body_pos[k], c(p[k]), &format!("frame {f} joint {k}"));
        }
        // Left little finger (model finger 2 at 25 + 6) -> MANO little1 (keypoint 17).
        close(conv.clip.frames[f].hands[0].keypoints[17], c(p[25 + 6]), "left little MCP");
    }
}

#[test]
fn bad_body_model_and_params_are_named() {
    let dir = tempfile::tempdir().unwrap();
    let mut rng = Lcg(3);
    let t = toy(52, &mut rng);
    let model_path = dir.path().join("m.npz");
    write_model(&t, &model_path);
    let p = dir.path().join("p.npz");
    {
        let mut w = NpzFile::create(&p);
        write_f64(&mut w, "poses", &[2, 165], &vec![0.0; 330]);
        write_f64(&mut w, "trans", &[2, 3], &[0.0; 6]);
        write_f64(&mut w, "mocap_framerate", &[], &[60.0]);
    }
    let e = load_smpl_clip(&p, &model_path).unwrap_err().to_string();
    assert!(e.contains("55 pose joints") && e.contains("52 joints"), "{e}");
    let e = load_smpl_clip(&model_path, &model_path).unwrap_err().to_string();
    assert!(e.contains("m.npz") && e.contains("neither AMASS"), "{e}");
    std::fs::write(dir.path().join("junk.npz"), b"not a zip").unwrap();
    let e = BodyModel::load(&dir.path().join("junk.npz")).unwrap_err().to_string();
    assert!(e.contains("junk.npz") && e.contains("not a readable .npz"), "{e}");
}

impl NpzFile {
    /// A 0-d string array as `np.savez(gender='female')` (`<U6`) or bytes (`|S6`) writes it.
    fn string(&mut self, name: &str, dtype: &str, value: &str) {
        self.0.start_file(format!("{name}.npy"), Default::default()).unwrap();
        let dtype = npyz::DType::new_scalar(dtype.parse().unwrap());
        let mut a = npyz::WriteOptions::<String>::new().dtype(dtype).shape(&[]).writer(&mut self.0).begin_nd().unwrap();
        a.push(&value.to_string()).unwrap();
        a.finish().unwrap();
    }
}

fn scaled(t: &Toy, s: f64) -> Toy {
    Toy { parents: t.parents.clone(), v: t.v.iter().map(|p| p.map(|x| x * s)).collect(), sd: t.sd.clone(), jr: t.jr.clone(), nb: t.nb }
}

fn random_poses(rng: &mut Lcg, n: usize, nj: usize) -> (Vec<f64>, Vec<f64>) {
    let mut poses = vec![0.0; n * nj * 3];
    let mut trans = vec![0.0; n * 3];
    for f in 0..n {
        for k in 0..nj * 3 {
            poses[f * nj * 3 + k] = 0.3 * rng.next();
        }
        poses[f * nj * 3] = std::f64::consts::FRAC_PI_2 + 0.1 * rng.next();
        for a in 0..3 {
            trans[f * 3 + a] = 0.3 * f as f64 / n as f64 + 0.01 * rng.next();
        }
    }
    (poses, trans)
}

#[test]
fn amass_gender_picks_the_body_model_and_a_still_hand_is_masked() {
    use bodyhand_motion::rig::neutral_open_hand;
    use nalgebra::{Quaternion, UnitQuaternion, Vector3};
    let dir = tempfile::tempdir().unwrap();
    let mut rng = Lcg(11);
    let base = toy(52, &mut rng);
    let models = dir.path().join("smplh");
    let (male, female) = (base.clone_toy(), scaled(&base, 0.92));
    for (g, t) in [("male", &male), ("female", &female), ("neutral", &scaled(&base, 0.96))] {
        std::fs::create_dir_all(models.join(g)).unwrap();
        write_model(t, &models.join(g).join("model.npz"));
    }
    let n = 6;
    let (mut poses, trans) = random_poses(&mut rng, n, 52);
    // The right hand (joints 37..52) holds one pose in every frame, as AMASS writes a
    // subset recorded without hand markers.
    for f in 1..n {
        let (a, b) = poses.split_at_mut(f * 156);
        b[111..156].copy_from_slice(&a[111..156]);
    }
    let betas: Vec<f64> = (0..16).map(|_| rng.next()).collect();
    let params_path = dir.path().join("B3_walk_poses.npz");
    {
        let mut w = NpzFile::create(&params_path);
        write_f64(&mut w, "poses", &[n as u64, 156], &poses);
        write_f64(&mut w, "trans", &[n as u64, 3], &trans);
        write_f64(&mut w, "betas", &[1, 16], &betas);
        w.string("gender", "<U6", "female");
        write_f64(&mut w, "mocap_framerate", &[], &[60.0]);
        write_f64(&mut w, "dmpls", &[n as u64, 8], &vec![0.0; n * 8]);
    }
    let conv = load_smpl_clip(&params_path, &models).unwrap();
    assert!(conv.body_model.ends_with("female/model.npz"), "{}", conv.body_model);
    assert_eq!((conv.gender.as_deref(), conv.surface_model.as_str(), conv.layout), (Some("female"), "smplh", "amass"));
    assert_eq!(conv.hands_captured, [true, false]);
    assert_eq!(conv.clip.flags.finger_mask, [true, true, true, true, true, false, false, false, false, false]);
    assert!(!conv.clip.flags.no_fingers_in_source);
    assert!(conv.notes.iter().any(|l| l.contains("right hand")), "{:?}", conv.notes);
    for f in 0..n {
        let tr = [trans[f * 3], trans[f * 3 + 1], trans[f * 3 + 2]];
        let (p, _, _) = expected_joints(&female, &betas[..10], &poses[f * 156..(f + 1) * 156], tr);
        let fr = &conv.clip.frames[f];
        for k in 0..22 {
            close(fr.body_pos[k], p[k], &format!("frame {f} joint {k} of the female model"));
        }
        close(fr.hands[0].keypoints[5], p[22], "left index MCP from the file");
        let q = fr.hands[1].wrist_quat;
        let wq = UnitQuaternion::from_quaternion(Quaternion::new(q[0], q[1], q[2], q[3]));
        let neutral = neutral_open_hand(1, &Vector3::from(fr.body_pos[21]), &wq, conv.clip.subject_height);
        for k in 0..21 {
            close(fr.hands[1].keypoints[k], neutral.keypoints[k], "right hand is the neutral open hand");
        }
    }
    // No gender in the file: the neutral model; a gender no model has: one line.
    let e = find_body_model(&models, Some("other"), "smplh", 52).unwrap_err().to_string();
    assert!(e.contains("no other smplh body model") && e.contains("3 .npz files"), "{e}");
    assert!(find_body_model(&models, None, "smplh", 52).unwrap().ends_with("neutral/model.npz"));
    // A model with another joint count is not taken for this file.
    assert!(find_body_model(&models, Some("female"), "smplx", 55).is_err());
}

impl Toy {
    fn clone_toy(&self) -> Toy {
        scaled(self, 1.0)
    }
}

#[test]
fn smplx_split_keys_give_the_clip_of_the_poses_layout() {
    let dir = tempfile::tempdir().unwrap();
    let mut rng = Lcg(21);
    let t = toy(55, &mut rng);
    let model_path = dir.path().join("SMPLX_MALE.npz");
    write_model(&t, &model_path);
    let n = 5;
    let (poses, trans) = random_poses(&mut rng, n, 55);
    let betas: Vec<f64> = (0..10).map(|_| rng.next()).collect();
    let full = dir.path().join("full.npz");
    {
        let mut w = NpzFile::create(&full);
        write_f64(&mut w, "poses", &[n as u64, 165], &poses);
        write_f64(&mut w, "trans", &[n as u64, 3], &trans);
        write_f64(&mut w, "betas", &[10], &betas);
        w.string("gender", "|S4", "male");
        write_f64(&mut w, "mocap_frame_rate", &[], &[120.0]);
    }
    // An AMASS SMPL-X stage-ii file: the same pose in blocks, per-frame betas (equal rows,
    // 16 of them cut to num_betas), the surface model named.
    let split = dir.path().join("split_stageii.npz");
    {
        let mut w = NpzFile::create(&split);
        let block = |start: usize, width: usize| -> Vec<f64> {
            (0..n).flat_map(|f| poses[f * 165 + start..f * 165 + start + width].to_vec()).collect()
        };
        for (key, start, width) in
            [("root_orient", 0, 3), ("pose_body", 3, 63), ("pose_jaw", 66, 3), ("pose_eye", 69, 6), ("pose_hand", 75, 90)]
        {
            write_f64(&mut w, key, &[n as u64, width as u64], &block(start, width));
        }
        write_f64(&mut w, "trans", &[n as u64, 3], &trans);
        let mut b16 = betas.clone();
        b16.extend([0.5; 6]);
        let rows: Vec<f64> = (0..n).flat_map(|_| b16.clone()).collect();
        write_f64(&mut w, "betas", &[n as u64, 16], &rows);
        w.array::<i64>("num_betas", &[], [10i64]);
        w.string("gender", "<U4", "male");
        w.string("surface_model_type", "<U5", "smplx");
        write_f64(&mut w, "mocap_frame_rate", &[], &[120.0]);
    }
    let a = load_smpl_clip(&full, &model_path).unwrap();
    let b = load_smpl_clip(&split, &dir.path().join("SMPLX_MALE.npz")).unwrap();
    assert_eq!((a.layout, b.layout), ("amass", "amass-split"));
    assert_eq!((a.gender.as_deref(), b.gender.as_deref()), (Some("male"), Some("male")));
    assert_eq!((a.surface_model.as_str(), b.surface_model.as_str()), ("smplx", "smplx"));
    assert_eq!(a.hands_captured, [true, true]);
    assert_eq!(a.clip.frames, b.clip.frames);
    assert!((a.clip.subject_height - b.clip.subject_height).abs() < 1e-12);
    // Without jaw and eyes (an SMPL+H file split the same way) the layout is SMPL+H.
    let smplh = dir.path().join("split_smplh.npz");
    {
        let mut w = NpzFile::create(&smplh);
        write_f64(&mut w, "root_orient", &[n as u64, 3], &vec![0.1; n * 3]);
        write_f64(&mut w, "pose_body", &[n as u64, 63], &vec![0.0; n * 63]);
        write_f64(&mut w, "pose_hand", &[n as u64, 90], &vec![0.2; n * 90]);
        write_f64(&mut w, "trans", &[n as u64, 3], &trans);
        write_f64(&mut w, "mocap_framerate", &[], &[30.0]);
    }
    let params = SmplParams::load(&smplh).unwrap();
    assert_eq!((params.joints_per_frame, params.surface_model.as_str(), params.layout), (52, "smplh", "amass-split"));
    assert_eq!(&params.poses[66..69], &[0.2; 3]);
    assert!(params.notes.iter().any(|l| l.contains("no betas")), "{:?}", params.notes);
}

#[test]
fn implausible_smpl_files_are_refused_in_one_line() {
    let dir = tempfile::tempdir().unwrap();
    let mut rng = Lcg(5);
    let t = toy(52, &mut rng);
    let model_path = dir.path().join("model.npz");
    write_model(&t, &model_path);
    let n = 8;
    let (poses, trans) = random_poses(&mut rng, n, 52);
    let write = |name: &str, trans: &[f64], surface: Option<&str>| {
        let p = dir.path().join(name);
        let mut w = NpzFile::create(&p);
        write_f64(&mut w, "poses", &[n as u64, 156], &poses);
        write_f64(&mut w, "trans", &[n as u64, 3], trans);
        write_f64(&mut w, "mocap_framerate", &[], &[30.0]);
        if let Some(s) = surface {
            w.string("surface_model_type", "<U5", s);
        }
        drop(w);
        p
    };
    // Translations in centimetres: the root would run at about 300 m/s.
    let cm: Vec<f64> = trans.iter().map(|x| x * 100.0).collect();
    let e = load_smpl_clip(&write("cm.npz", &cm, None), &model_path).unwrap_err().to_string();
    assert!(e.contains("cm.npz") && e.contains("m/s") && e.contains("not in metres") && !e.contains('\n'), "{e}");
    let e = load_smpl_clip(&write("wrong.npz", &trans, Some("smplx")), &model_path).unwrap_err().to_string();
    assert!(e.contains("wrong.npz") && e.contains("surface_model_type is \"smplx\"") && e.contains("52 joints"), "{e}");
    // A body model twice the size: 3.5 m tall.
    let giant = dir.path().join("giant.npz");
    write_model(&scaled(&t, 2.0), &giant);
    let e = load_smpl_clip(&write("ok.npz", &trans, Some("smplh")), &giant).unwrap_err().to_string();
    assert!(e.contains("ok.npz") && e.contains("implausible subject height 3.5") && e.contains("giant.npz"), "{e}");
    assert!(load_smpl_clip(&write("ok.npz", &trans, Some("smplh")), &model_path).is_ok());
}

/// Pickle bytes as numpy (protocol 3) writes an object array holding a dict of arrays.
struct Pickle {
    b: Vec<u8>,
    f8_memoized: bool,
}

impl Pickle {
    fn new() -> Pickle {
        Pickle { b: vec![0x80, 3], f8_memoized: false }
    }
    fn str(&mut self, s: &str) {
        self.b.push(b'X');
        self.b.extend((s.len() as u32).to_le_bytes());
        self.b.extend(s.as_bytes());
    }
    fn int(&mut self, v: u32) {
        self.b.push(b'J');
        self.b.extend(v.to_le_bytes());
    }
    /// `numpy.dtype(kind)` with its BUILD state; the f8 one is memoized and reused as
    /// numpy's pickler does.
    fn dtype(&mut self, kind: &str) {
        if kind == "f8" && self.f8_memoized {
            self.b.extend([b'h', 7]);
            return;
        }
        self.b.extend(b"cnumpy\ndtype\n");
        self.str(kind);
        self.b.extend([0x89, 0x88, 0x87, b'R', b'(', b'K', 3]);
        self.str(if kind == "O8" { "|" } else { "<" });
        self.b.extend(b"NNN");
        self.b.extend([b'J', 0xff, 0xff, 0xff, 0xff, b'J', 0xff, 0xff, 0xff, 0xff, b'K', 0x3f, b't', b'b']);
        if kind == "f8" {
            self.b.extend([b'q', 7]);
            self.f8_memoized = true;
        }
    }
    fn reconstruct(&mut self, shape: &[usize]) {
        self.b.extend(b"cnumpy.core.multiarray\n_reconstruct\ncnumpy\nndarray\n");
        self.b.extend([b'K', 0, 0x85, b'C', 1, b'b', 0x87, b'R', b'(', b'K', 1, b'(']);
        for &d in shape {
            self.int(d as u32);
        }
        self.b.push(b't');
    }
    fn f64_array(&mut self, shape: &[usize], data: &[f64]) {
        self.reconstruct(shape);
        self.dtype("f8");
        self.b.push(0x89);
        self.b.push(b'B');
        self.b.extend(((data.len() * 8) as u32).to_le_bytes());
        for x in data {
            self.b.extend(x.to_le_bytes());
        }
        self.b.extend([b't', b'b']);
    }
    /// A 0-d object array of one dict, whose entries `fill` writes (key, value pairs).
    fn object_dict(mut self, fill: impl FnOnce(&mut Pickle)) -> Vec<u8> {
        self.reconstruct(&[]);
        self.dtype("O8");
        self.b.extend([0x89, b']', b'(', b'}', b'(']);
        fill(&mut self);
        self.b.extend([b'u', b'e', b't', b'b', b'.']);
        self.b
    }
}

impl NpzFile {
    /// An object-array entry (`descr` `|O`, shape ()) holding `pickle`.
    fn object(&mut self, name: &str, pickle: &[u8]) {
        use std::io::Write;
        self.0.start_file(format!("{name}.npy"), Default::default()).unwrap();
        let mut header = "{'descr': '|O', 'fortran_order': False, 'shape': (), }".to_string();
        while !(10 + header.len() + 1).is_multiple_of(64) {
            header.push(' ');
        }
        header.push('\n');
        self.0.write_all(b"\x93NUMPY\x01\x00").unwrap();
        self.0.write_all(&(header.len() as u16).to_le_bytes()).unwrap();
        self.0.write_all(header.as_bytes()).unwrap();
        self.0.write_all(pickle).unwrap();
    }
}

#[test]
fn grab_file_as_distributed_reads_its_pickled_body_dict() {
    let dir = tempfile::tempdir().unwrap();
    let mut rng = Lcg(17);
    let t = toy(55, &mut rng);
    let model_path = dir.path().join("smplx_male.npz");
    write_model(&t, &model_path);
    let n = 4;
    let fullpose: Vec<f64> = (0..n * 165).map(|_| 0.2 * rng.next()).collect();
    let transl: Vec<f64> = (0..n * 3).map(|k| 0.01 * (k / 3) as f64 + 0.01 * rng.next()).collect();
    // GRAB's layout: `body`, `lhand`, `rhand`, `object` as pickled dicts; the body's hand
    // poses as 24 PCA components (which the reader must not use: fullpose has them decoded).
    let pca: Vec<f64> = (0..n * 24).map(|_| rng.next()).collect();
    let body = Pickle::new().object_dict(|p| {
        p.str("params");
        p.b.extend([b'}', b'(']);
        for (k, shape, data) in [
            ("transl", vec![n, 3], &transl),
            ("fullpose", vec![n, 165], &fullpose),
            ("left_hand_pose", vec![n, 24], &pca),
            ("right_hand_pose", vec![n, 24], &pca),
        ] {
            p.str(k);
            p.f64_array(&shape, data);
        }
        p.b.push(b'u');
        p.str("vtemp");
        p.str("tools/subject_meshes/male/s1.ply");
    });
    let hand = Pickle::new().object_dict(|p| {
        p.str("vtemp");
        p.str("tools/subject_meshes/male/s1_rhand.ply");
    });
    let seq = dir.path().join("s1_apple_eat_1.npz");
    {
        let mut w = NpzFile::create(&seq);
        w.string("gender", "<U4", "male");
        write_f64(&mut w, "framerate", &[], &[120.0]);
        w.array::<i64>("n_comps", &[], [24i64]);
        w.object("body", &body);
        w.object("lhand", &hand);
        w.object("rhand", &hand);
    }
    let flat = dir.path().join("flat.npz");
    {
        let mut w = NpzFile::create(&flat);
        write_f64(&mut w, "body.params.fullpose", &[n as u64, 165], &fullpose);
        write_f64(&mut w, "body.params.transl", &[n as u64, 3], &transl);
        write_f64(&mut w, "framerate", &[], &[120.0]);
    }
    let a = load_smpl_clip(&seq, &model_path).unwrap();
    let b = load_smpl_clip(&flat, &model_path).unwrap();
    assert_eq!((a.layout, a.gender.as_deref(), a.surface_model.as_str()), ("grab", Some("male"), "smplx"));
    assert_eq!(a.clip.frames, b.clip.frames);
    assert!(a.notes.iter().any(|l| l.contains("s1.ply")), "{:?}", a.notes);
    // A truncated pickle is one error line naming the file and the entry.
    let cut = dir.path().join("cut.npz");
    {
        let mut w = NpzFile::create(&cut);
        write_f64(&mut w, "framerate", &[], &[120.0]);
        w.object("body", &body[..body.len() / 2]);
    }
    let e = load_smpl_clip(&cut, &model_path).unwrap_err().to_string();
    assert!(e.contains("cut.npz") && e.contains("\"body\"") && e.contains("pickle"), "{e}");
}
