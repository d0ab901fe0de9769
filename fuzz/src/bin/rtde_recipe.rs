//! The client's data path: a DATA payload (first byte the recipe id, the rest the fields) against
//! the output recipe the client sets up from `SAMPLE_FIELDS`, built as its `checked_recipe` does
//! (the controller's reply parsed by `Recipe::from_reply`, each type checked against
//! `output_type`). Fields come out in order, all or none, of the recipe's types, and encode back to
//! the same bytes; the sample they make answers `motion_allowed`. The same bytes, read as text, are
//! also parsed as a setup reply of the sample fields.

use flowrt_runtime::robot_program::ProgramState;
use flowrt_runtime::rtde::{
    FieldType, HEADER_LEN, Recipe, RobotSample, SAMPLE_FIELDS, Value, output_type,
};

/// What the client builds from a controller that answers every field with its own type.
fn client_recipe(id: u8) -> Recipe {
    let types: Vec<&str> = SAMPLE_FIELDS
        .iter()
        .map(|n| output_type(n).expect("a sample field").name())
        .collect();
    let recipe = Recipe::from_reply(id, &SAMPLE_FIELDS, &types.join(",")).expect("the setup reply");
    checked(&recipe);
    recipe
}

/// `checked_recipe`'s check: every field the table knows has the table's type.
fn checked(recipe: &Recipe) -> bool {
    SAMPLE_FIELDS
        .iter()
        .zip(recipe.types())
        .all(|(n, &got)| output_type(n).is_none_or(|t| t == got))
}

/// `RobotSample::set` (crate-private), field by field.
fn set(s: &mut RobotSample, field: usize, v: Value) {
    match (field, v) {
        (0, Value::Double(x)) => s.timestamp_s = x,
        (1, Value::Vector6d(x)) => s.actual_q_rad = x,
        (2, Value::Vector6d(x)) => s.actual_qd_rad_s = x,
        (3, Value::Vector6d(x)) => s.actual_tcp_pose = x,
        (4, Value::Vector6d(x)) => s.actual_tcp_speed = x,
        (5, Value::Vector6d(x)) => s.target_q_rad = x,
        (6, Value::Vector6d(x)) => s.target_tcp_pose = x,
        (7, Value::Int32(x)) => s.robot_mode = x,
        (8, Value::Int32(x)) => s.safety_mode = x,
        (9, Value::Uint32(x)) => s.runtime_state = x,
        (10, Value::Uint32(x)) => s.robot_status_bits = x,
        (11, Value::Uint32(x)) => s.safety_status_bits = x,
        (12, Value::Double(x)) => s.speed_scaling = x,
        (13, Value::Int32(x)) => s.program.state = ProgramState::from_code(x),
        (14, Value::Int32(x)) => s.program.last_seq = x,
        (15, Value::Double(x)) => s.program.gripper_width_m = x,
        (i, v) => panic!("field {i} ({}) decoded as {v:?}", SAMPLE_FIELDS[i]),
    }
}

fn main() {
    let recipe = client_recipe(1);
    let mut values: Vec<Value> = Vec::with_capacity(SAMPLE_FIELDS.len());
    let mut out = vec![0u8; recipe.package_len()];
    afl::fuzz!(|data: &[u8]| {
        let Some((&recipe_id, payload)) = data.split_first() else {
            return;
        };
        values.clear();
        let mut sample = RobotSample::default();
        let result = recipe.decode(recipe_id, payload, |i, v| {
            assert_eq!(i, values.len(), "fields out of order");
            assert_eq!(v.field_type(), recipe.types()[i], "field {i}");
            values.push(v);
            set(&mut sample, i, v);
        });
        match result {
            Ok(()) => {
                assert_eq!(recipe_id, recipe.id());
                assert_eq!(values.len(), SAMPLE_FIELDS.len());
                let n = recipe
                    .encode(&mut out, |i, _| values[i])
                    .expect("decoded values encode");
                assert_eq!(n, recipe.package_len());
                assert_eq!(out[HEADER_LEN], recipe_id);
                assert_eq!(&out[HEADER_LEN + 1..n], payload, "fields encode back");
                let _ = std::hint::black_box(sample.motion_allowed());
            }
            Err(_) => assert!(values.is_empty(), "a bad payload handed out fields"),
        }

        // The setup reply path: the controller's comma-separated types for the sample fields.
        if let Ok(types) = std::str::from_utf8(payload) {
            if let Ok(r) = Recipe::from_reply(recipe_id, &SAMPLE_FIELDS, types) {
                assert_eq!(r.types().len(), SAMPLE_FIELDS.len());
                assert_ne!(r.id(), 0, "recipe id 0 is a refusal");
                let want: usize = r.types().iter().map(|t: &FieldType| t.size()).sum();
                assert_eq!(r.package_len(), HEADER_LEN + 1 + want);
                if checked(&r) {
                    assert_eq!(r.types(), recipe.types());
                }
            }
        }
    });
}
