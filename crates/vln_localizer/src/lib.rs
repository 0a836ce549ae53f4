//! Language indexing and spatial goals: grounding macro-actions on the visual-language map.
