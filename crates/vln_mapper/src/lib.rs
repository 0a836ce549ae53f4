//! Online visual-language map: sparse feature grid, projection, fusion, save and load.
