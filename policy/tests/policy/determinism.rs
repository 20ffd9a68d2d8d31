//! Same seed → same weights and same samples, bit for bit.

use haptic_policy::*;

use crate::common::{flat, random_obs, randomize_output_layer, tiny_cfg};

#[test]
fn same_seed_same_weights_and_samples_other_seed_differs() {
    for kind in [PolicyKind::Baseline, PolicyKind::Teacher] {
        let cfg = tiny_cfg(kind, ObsMode::State);
        let (m1, p1) = FlowModel::init(&cfg, 9).unwrap();
        let (m2, p2) = FlowModel::init(&cfg, 9).unwrap();
        let (_m3, p3) = FlowModel::init(&cfg, 10).unwrap();
        assert_eq!(
            flat(&p1),
            flat(&p2),
            "{kind:?}: same seed, same initial weights"
        );
        assert_ne!(
            flat(&p1),
            flat(&p3),
            "{kind:?}: another seed, other weights"
        );
        // the output layer starts at zero: perturb weights identically so samples
        // depend on them
        for p in [&p1, &p2] {
            randomize_output_layer(p, 1, 0.1);
        }
        let obs = random_obs(&cfg, &mut SeededRng::new(3), 2);
        let mut a = FlowPolicy::new(m1, p1, 77);
        let mut b = FlowPolicy::new(m2, p2, 77);
        let c1 = a.act(&obs).unwrap();
        let c2 = b.act(&obs).unwrap();
        assert_eq!(c1, c2, "{kind:?}: same seed, same samples");
        let c3 = a.act(&obs).unwrap();
        assert_ne!(c1, c3, "{kind:?}: the next chunk draws new noise");
        a.reset();
        assert_eq!(
            a.act(&obs).unwrap(),
            c1,
            "{kind:?}: reset rewinds the noise"
        );
        a.set_seed(78);
        assert_ne!(a.act(&obs).unwrap(), c1, "{kind:?}: another noise seed");
    }
}
