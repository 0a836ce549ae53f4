//! Layered configuration: a profile's section and what a node or a task file sets. Mappings merge
//! key by key (the upper layer wins), except that a mapping whose `kind` tag differs replaces the
//! lower one whole (another variant of a tagged enum keeps none of the old one's fields); any other
//! value is replaced whole. Values are JSON trees, the form ROS parameters and serde both speak.

use serde_json::Value;

/// Lays `upper` over `base`: keys of both mappings merge recursively, `upper` wins elsewhere.
pub fn merge_over(base: &mut Value, upper: &Value) {
    match (base, upper) {
        (Value::Object(b), Value::Object(u))
            if b.get("kind").is_none_or(|k| u.get("kind").is_none_or(|uk| uk == k)) =>
        {
            for (key, value) in u {
                match b.get_mut(key) {
                    Some(slot) => merge_over(slot, value),
                    None => {
                        b.insert(key.clone(), value.clone());
                    }
                }
            }
        }
        (slot, value) => *slot = value.clone(),
    }
}

#[cfg(test)]
mod tests {
    use serde_json::json;

    use super::*;

    #[test]
    fn mappings_merge_and_the_upper_layer_wins() {
        let mut base = json!({"sim": {"odometry": {"translation_scale": 1.03, "rotation_noise_frac": 0.02}, "seed": 1}, "x": [1, 2]});
        merge_over(&mut base, &json!({"sim": {"odometry": {"translation_scale": 1.25}}, "x": [3]}));
        assert_eq!(
            base,
            json!({"sim": {"odometry": {"translation_scale": 1.25, "rotation_noise_frac": 0.02}, "seed": 1}, "x": [3]})
        );
        let mut tagged = json!({"semantics": {"kind": "ground_truth", "output_width": 160}});
        merge_over(&mut tagged, &json!({"semantics": {"kind": "lseg_like", "block_px": 16}}));
        assert_eq!(tagged, json!({"semantics": {"kind": "lseg_like", "block_px": 16}}));
        merge_over(&mut tagged, &json!({"semantics": {"seed": 3}}));
        assert_eq!(tagged, json!({"semantics": {"kind": "lseg_like", "block_px": 16, "seed": 3}}));
        let mut scalar = json!(1);
        merge_over(&mut scalar, &json!({"a": 1}));
        assert_eq!(scalar, json!({"a": 1}));
    }
}
