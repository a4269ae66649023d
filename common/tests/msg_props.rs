//! Decoding never panics: random bytes, truncated and bit-flipped valid
//! payloads all come back as values that validate or as typed errors.

use proptest::prelude::*;
use rrtqx_common::geometry::{Obstacle, Shape, Vec3};
use rrtqx_common::msg::*;

fn decode_all(bytes: &[u8]) -> usize {
    // Each decoder must return without panicking; count the successes.
    [
        decode::<NavRequest>(bytes).is_ok(),
        decode::<NavReply>(bytes).is_ok(),
        decode::<MapEdit>(bytes).is_ok(),
        decode::<TrackedObstacles>(bytes).is_ok(),
        decode::<MapSnapshot>(bytes).is_ok(),
        decode::<VehicleState>(bytes).is_ok(),
        decode::<AttitudeThrust>(bytes).is_ok(),
        decode::<VehicleCommand>(bytes).is_ok(),
        decode::<NavStatus>(bytes).is_ok(),
        decode::<Plan>(bytes).is_ok(),
        decode::<TreeUpdate>(bytes).is_ok(),
        decode::<TreeQuery>(bytes).is_ok(),
        decode::<LearningStatus>(bytes).is_ok(),
        decode::<MapQuery>(bytes).is_ok(),
    ]
    .iter()
    .filter(|ok| **ok)
    .count()
}

fn f() -> impl Strategy<Value = f64> {
    -1e3..1e3f64
}

prop_compose! {
    fn vehicle_state()(seq in any::<u64>(), t in 0.0..1e4f64, p in [f(), f(), f()],
                       v in [f(), f(), f()], w in [f(), f(), f()], armed in any::<bool>(),
                       battery in 0.0..1.0f64) -> VehicleState {
        VehicleState {
            seq, stamp_s: t, p_world: p, v_world: v, q_world_from_body: [1.0, 0.0, 0.0, 0.0],
            omega_body: w, armed, landed: !armed, offboard_loss: false, battery,
        }
    }
}

prop_compose! {
    fn map_edit()(id in "[a-z0-9-]{1,12}", c in [f(), f(), f()], r in 0.01..5.0f64,
                  which in 0..3u8) -> MapEdit {
        let shape = match which {
            0 => Shape::Sphere { radius: r },
            1 => Shape::Box { half_extents: [r, r * 0.5, r * 2.0] },
            _ => Shape::Cylinder { radius: r, half_height: r * 3.0 },
        };
        MapEdit::Upsert(Obstacle::new(id, shape, Vec3::from(c)))
    }
}

/// Every value that decodes also validates: no NaN reaches a consumer.
fn assert_valid_if_ok(bytes: &[u8]) {
    if let Ok(s) = decode::<VehicleState>(bytes) {
        assert!(s.p_world.iter().chain(&s.v_world).chain(&s.omega_body).all(|x| x.is_finite()));
        assert!(s.stamp_s.is_finite());
    }
    if let Ok(MapEdit::Upsert(o)) = decode::<MapEdit>(bytes) {
        assert!(o.shape.is_valid() && o.center.iter().all(|x| x.is_finite()));
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    #[test]
    fn random_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..256)) {
        decode_all(&bytes);
        assert_valid_if_ok(&bytes);
    }

    #[test]
    fn random_bytes_behind_a_valid_header_never_panic(tag in 0u8..16,
            body in proptest::collection::vec(any::<u8>(), 0..256)) {
        let mut bytes = vec![FORMAT_VERSION, tag];
        bytes.extend(body);
        decode_all(&bytes);
        assert_valid_if_ok(&bytes);
    }

    #[test]
    fn truncated_state_is_an_error(s in vehicle_state(), cut in 0usize..200) {
        let bytes = encode(&s);
        let cut = cut % bytes.len();
        prop_assert!(decode::<VehicleState>(&bytes[..cut]).is_err());
        prop_assert_eq!(decode::<VehicleState>(&bytes).unwrap(), s);
    }

    #[test]
    fn bit_flipped_payloads_never_panic(s in vehicle_state(), e in map_edit(),
            bit in 0usize..4096) {
        for mut bytes in [encode(&s), encode(&e)] {
            let i = (bit / 8) % bytes.len();
            bytes[i] ^= 1 << (bit % 8);
            decode_all(&bytes);
            assert_valid_if_ok(&bytes);
        }
    }

    #[test]
    fn a_payload_only_decodes_as_its_own_type(s in vehicle_state()) {
        let bytes = encode(&s);
        prop_assert_eq!(decode_all(&bytes), 1);
    }
}

#[test]
fn non_finite_fields_are_named() {
    let bad = MapEdit::Upsert(Obstacle::new(
        "x",
        Shape::Sphere { radius: 1.0 },
        Vec3::new(0.0, f64::NAN, 0.0),
    ));
    let e = decode::<MapEdit>(&encode(&bad)).unwrap_err();
    assert_eq!(e, DecodeError::NonFinite { message: "MapEdit", field: "obstacle" });
    let neg = MapEdit::Upsert(Obstacle::new("y", Shape::Sphere { radius: -1.0 }, Vec3::zeros()));
    assert!(matches!(decode::<MapEdit>(&encode(&neg)), Err(DecodeError::Invalid { .. })));
}
