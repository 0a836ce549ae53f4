//! The visual and text encoders on the generated test models: outputs equal Python onnxruntime's,
//! contracts are enforced at load, the text encoder is meaningful and cached.

// Test helpers outside #[test] functions unwrap too.
#![allow(clippy::unwrap_used)]

mod common;

use std::collections::BTreeMap;

use common::{dot, f32s, i64s, max_abs_diff, model, reference};
use vln_models::{
    CameraFrame, ExecutionProvider, GroundTruthSemanticEncoder, GroundTruthSemanticsConfig,
    LsegEncoderConfig, ModelError, OnnxTextEncoder, OnnxVisualEncoder, RuntimeOptions, TextEncoder,
    TextEncoderConfig, VisualEncoder,
};

fn visual(name: &str, input_size: Option<[u32; 2]>) -> Result<OnnxVisualEncoder, ModelError> {
    OnnxVisualEncoder::load(&LsegEncoderConfig { model_path: model(name), input_size, ..Default::default() })
}

fn text(name: &str) -> OnnxTextEncoder {
    OnnxTextEncoder::load(&TextEncoderConfig { model_path: model(name), ..Default::default() }).unwrap()
}

#[test]
fn visual_encoder_matches_python_onnxruntime() {
    let reference = reference();
    let r = &reference["visual_encoder"];
    let (h, w) = (r["rgb_height"].as_u64().unwrap() as u32, r["rgb_width"].as_u64().unwrap() as u32);
    let rgb: Vec<u8> = i64s(&r["rgb_hwc_u8"]).into_iter().map(|v| v as u8).collect();
    let mut encoder = visual("visual_encoder.onnx", Some([w, h])).unwrap();
    let c = reference["channels"].as_u64().unwrap() as usize;
    assert_eq!(encoder.feature_dim(), c);
    let features = encoder.encode(&CameraFrame { width: w, height: h, rgb: &rgb, object_ids: None }).unwrap();
    let shape: Vec<usize> = i64s(&r["features_shape"]).into_iter().map(|v| v as usize).collect();
    assert_eq!(vec![1, features.c, features.h, features.w], shape);
    let diff = max_abs_diff(&features.data, &f32s(&r["features"]));
    assert!(diff < 1e-5, "max difference to Python onnxruntime {diff}");
    // L2-normalised per pixel
    let mut px = vec![0.0; c];
    for (x, y) in [(0, 0), (features.w - 1, features.h - 1), (3, 2)] {
        assert!(features.pixel_into(x, y, &mut px));
        assert!((dot(&px, &px) - 1.0).abs() < 1e-4);
    }
}

#[test]
fn visual_encoder_resizes_frames_to_its_input_size() {
    let mut encoder = visual("visual_encoder.onnx", Some([40, 24])).unwrap();
    let rgb = vec![128u8; 80 * 48 * 3];
    let f = encoder.encode(&CameraFrame { width: 80, height: 48, rgb: &rgb, object_ids: None }).unwrap();
    assert_eq!((f.h, f.w), (6, 10));
    let bad = encoder.encode(&CameraFrame { width: 80, height: 48, rgb: &rgb[1..], object_ids: None });
    assert!(matches!(bad, Err(ModelError::InvalidInput(_))));
}

#[test]
fn visual_encoder_with_dynamic_size_runs_at_the_frame_size() {
    let mut encoder = visual("visual_encoder.onnx", None).unwrap();
    assert_eq!(encoder.input_size(), None);
    let rgb = vec![128u8; 80 * 48 * 3];
    let f = encoder.encode(&CameraFrame { width: 80, height: 48, rgb: &rgb, object_ids: None }).unwrap();
    assert_eq!((f.h, f.w), (12, 20));
    // Sliding windows need a window size.
    let err = OnnxVisualEncoder::load(&LsegEncoderConfig {
        model_path: model("visual_encoder.onnx"),
        preprocess: vln_models::Preprocess::Windows,
        ..Default::default()
    })
    .unwrap_err();
    assert!(matches!(err, ModelError::Config(_)), "{err}");
    assert!(err.to_string().contains("input_size"), "{err}");
}

#[test]
fn wrong_visual_encoder_is_rejected_naming_the_tensor() {
    let err = visual("wrong_visual_encoder.onnx", Some([40, 24])).unwrap_err();
    match &err {
        ModelError::ContractViolation { tensor, expected, actual, .. } => {
            assert_eq!(tensor, "image");
            assert_eq!(expected, "f32 [1,3,H,W]");
            assert_eq!(actual, "f32 [1,1,height,width]");
        }
        other => panic!("expected a contract violation, got {other}"),
    }
    let text = err.to_string();
    assert!(text.contains("`image`") && text.contains("wrong_visual_encoder.onnx"), "{text}");
}

#[test]
fn a_policy_is_not_a_visual_encoder() {
    let err = visual("point_goal_policy.onnx", Some([40, 24])).unwrap_err();
    match err {
        ModelError::ContractViolation { tensor, actual, .. } => {
            assert_eq!(tensor, "image");
            assert!(actual.contains("no such input"), "{actual}");
        }
        other => panic!("expected a contract violation, got {other}"),
    }
}

#[test]
fn missing_model_file_says_how_to_get_it() {
    let err = OnnxVisualEncoder::load(&LsegEncoderConfig {
        model_path: "/nonexistent/lseg.onnx".into(),
        ..Default::default()
    })
    .unwrap_err();
    assert!(matches!(err, ModelError::ModelFileMissing { .. }));
    assert!(err.to_string().contains("export_lseg.py"), "{err}");
}

#[test]
fn unavailable_execution_provider_is_a_clear_error() {
    let providers = vln_models::runtime::available_providers().unwrap();
    assert!(providers.contains(&"cpu"));
    if providers.contains(&"cuda") {
        return; // a GPU build of the library: nothing to refuse here
    }
    let err = OnnxVisualEncoder::load(&LsegEncoderConfig {
        model_path: model("visual_encoder.onnx"),
        input_size: Some([40, 24]),
        runtime: RuntimeOptions { execution_provider: ExecutionProvider::Cuda, ..Default::default() },
        ..Default::default()
    })
    .unwrap_err();
    match &err {
        ModelError::ExecutionProviderUnavailable { asked, available } => {
            assert_eq!(asked, "cuda");
            assert!(available.contains("cpu"), "{available}");
        }
        other => panic!("expected ExecutionProviderUnavailable, got {other}"),
    }
    assert!(err.to_string().contains("onnxruntime-gpu"), "{err}");
}

#[test]
fn text_encoder_matches_python_onnxruntime() {
    let reference = reference();
    let r = &reference["text_encoder"];
    let labels: Vec<String> =
        r["labels"].as_array().unwrap().iter().map(|v| v.as_str().unwrap().to_string()).collect();
    let mut encoder = text("text_encoder.onnx");
    // the Rust tokenizer gives the ids the reference was computed from
    for (label, ids) in labels.iter().zip(r["token_ids"].as_array().unwrap()) {
        assert_eq!(encoder.tokenizer().encode(label).unwrap(), i64s(ids), "{label}");
    }
    let refs: Vec<&str> = labels.iter().map(String::as_str).collect();
    let embeddings = encoder.encode(&refs).unwrap();
    assert_eq!(vec![embeddings.len() as i64, embeddings.dim as i64], i64s(&r["embeddings_shape"]));
    let diff = max_abs_diff(&embeddings.data, &f32s(&r["embeddings"]));
    assert!(diff < 1e-5, "max difference to Python onnxruntime {diff}");
}

#[test]
fn text_embeddings_are_meaningful() {
    let mut encoder = text("text_encoder.onnx");
    let e = encoder.encode(&["green chair", "chair", "box", "red chair"]).unwrap();
    let row = |i| e.row(i).unwrap();
    for i in 0..4 {
        assert!((dot(row(i), row(i)) - 1.0).abs() < 1e-5, "row {i} is unit length");
    }
    let to_chair = dot(row(0), row(1));
    let to_box = dot(row(0), row(2));
    assert!(to_chair > 0.5, "green chair ~ chair: {to_chair}");
    assert!(to_chair > to_box + 0.4, "green chair is closer to chair ({to_chair}) than to box ({to_box})");
    assert!(dot(row(3), row(1)) > dot(row(3), row(2)) + 0.4, "red chair ~ chair, not box");
}

#[test]
fn repeated_labels_do_not_run_the_model_again() {
    let mut encoder = text("text_encoder.onnx");
    let first = encoder.encode(&["chair", "box", "chair"]).unwrap();
    assert_eq!(encoder.model_runs(), 1);
    assert_eq!(encoder.cached(), 2);
    assert_eq!(first.row(0), first.row(2));
    let again = encoder.encode(&["box", "chair"]).unwrap();
    assert_eq!(encoder.model_runs(), 1, "cached labels cost no model run");
    assert_eq!(again.row(0), first.row(1));
    encoder.encode(&["box", "counter"]).unwrap();
    assert_eq!(encoder.model_runs(), 2, "only the new label runs the model");
    assert_eq!(encoder.cached(), 3);
}

#[test]
fn wrong_models_are_not_text_encoders() {
    let err = OnnxTextEncoder::load(&TextEncoderConfig {
        model_path: model("visual_encoder.onnx"),
        ..Default::default()
    })
    .unwrap_err();
    match err {
        ModelError::ContractViolation { tensor, .. } => assert_eq!(tensor, "token_ids"),
        other => panic!("expected a contract violation, got {other}"),
    }
}

#[test]
fn ground_truth_and_onnx_paths_are_interchangeable() {
    // The ground-truth encoder's features live in the text encoder's space, with the same C as the
    // ONNX visual test encoder, so a mapper can take either.
    let mut text_encoder = text("text_encoder.onnx");
    let labels = BTreeMap::from([(1u32, "chair".to_string()), (2, "box".to_string())]);
    let config = GroundTruthSemanticsConfig { output_width: 4, output_height: 2, ..Default::default() };
    let mut gt = GroundTruthSemanticEncoder::new(config, &labels, &mut text_encoder).unwrap();
    let onnx = visual("visual_encoder.onnx", Some([40, 24])).unwrap();
    assert_eq!(gt.feature_dim(), onnx.feature_dim());
    let ids: Vec<u32> = (0..8 * 4).map(|i| if i % 8 < 4 { 1 } else { 2 }).collect();
    let rgb = vec![0u8; 8 * 4 * 3];
    let f = gt.encode(&CameraFrame { width: 8, height: 4, rgb: &rgb, object_ids: Some(&ids) }).unwrap();
    let q = text_encoder.encode(&["chair", "box", "green chair"]).unwrap();
    let mut px = vec![0.0; f.c];
    assert!(f.pixel_into(0, 0, &mut px));
    assert!((dot(&px, q.row(0).unwrap()) - 1.0).abs() < 1e-5, "left half is the chair");
    assert!(dot(&px, q.row(2).unwrap()) > dot(&px, q.row(1).unwrap()), "'green chair' finds the chair");
    assert!(f.pixel_into(3, 1, &mut px));
    assert!((dot(&px, q.row(1).unwrap()) - 1.0).abs() < 1e-5, "right half is the box");
}
