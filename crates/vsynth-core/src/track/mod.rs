//! Point tracking shared by the sprites and panorama pipelines.
