//! Rotating/zooming camera simulator with exact homographies, masks and background (panorama tests).
