//! Import of CVAT video annotations ("CVAT for video 1.1" XML) as the user
//! keyframes of the analysis (thesis §2.3.1.3: per vehicle, keyframes with a
//! mask polygon and a window around the vehicle and its shadow).
//!
//! Each `<track>` becomes one vehicle (id `<label>-<track id>`). Its
//! keyframes are the `<polygon>` (or `<box>`, as a 4-vertex polygon) elements
//! with `keyframe="1"` and `outside="0"`; frames CVAT interpolated are not
//! keyframes and are skipped. CVAT puts pixel corners at integers (the image
//! spans `0..width`), vsynth pixel centres, so points move by -0.5. The window
//! is the polygon's bounds grown by [`CvatParams::window_margin`], clipped
//! to the frame.
//!
//! Errors name the track by its CVAT id: `track[3].keyframes` (fewer than 3
//! keyframes), `track[3].polygon[frame=12].points` (a vertex outside the
//! frame or unparsable points).

use quick_xml::events::{BytesStart, Event};
use serde::{Deserialize, Serialize};
use vsynth_core::geometry::Point;

use crate::annotation::{Keyframe, Rect, VehicleAnnotation};
use crate::TrafficError;

/// Settings of the CVAT import.
#[cfg_attr(feature = "schema", derive(utoipa::ToSchema))]
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CvatParams {
    /// Import only tracks with this label (e.g. `car`); all tracks when absent.
    pub label: Option<String>,
    /// Margin added on each side of a polygon's bounds to make the keyframe
    /// window (room for the shadow), as a fraction of the polygon's larger side; 0..=2.
    pub window_margin: f64,
}

impl Default for CvatParams {
    fn default() -> Self {
        Self {
            label: None,
            window_margin: 0.25,
        }
    }
}

impl CvatParams {
    pub fn validate(&self) -> Result<(), TrafficError> {
        if !(self.window_margin.is_finite() && (0.0..=2.0).contains(&self.window_margin)) {
            return Err(TrafficError::invalid(
                "window_margin",
                "a number in 0..=2",
                self.window_margin,
            ));
        }
        Ok(())
    }
}

/// One shape of a track as read.
struct Shape {
    /// `polygon` or `box`.
    kind: &'static str,
    frame: u64,
    points: Vec<Point>,
}

struct Track {
    id: String,
    label: String,
    shapes: Vec<Shape>,
}

fn xml_error(e: impl std::fmt::Display) -> TrafficError {
    TrafficError::invalid("xml", "CVAT for video 1.1 XML", e.to_string())
}

fn attr(e: &BytesStart, name: &str) -> Result<Option<String>, TrafficError> {
    for a in e.attributes() {
        let a = a.map_err(xml_error)?;
        if a.key.as_ref() == name.as_bytes() {
            return Ok(Some(a.unescape_value().map_err(xml_error)?.into_owned()));
        }
    }
    Ok(None)
}

fn parse_points(s: &str) -> Option<Vec<Point>> {
    s.split(';')
        .filter(|p| !p.trim().is_empty())
        .map(|p| {
            let (x, y) = p.split_once(',')?;
            let (x, y) = (x.trim().parse::<f64>().ok()?, y.trim().parse::<f64>().ok()?);
            (x.is_finite() && y.is_finite()).then_some([x, y])
        })
        .collect()
}

/// Read one `<polygon>`/`<box>` of track `tid`; None when it is not a visible keyframe.
fn shape(e: &BytesStart, tid: &str) -> Result<Option<Shape>, TrafficError> {
    let frame_s = attr(e, "frame")?.unwrap_or_default();
    let frame: u64 = frame_s.trim().parse().map_err(|_| {
        TrafficError::invalid(
            format!("track[{tid}].frame"),
            "a frame index",
            format!("{frame_s:?}"),
        )
    })?;
    let flag = |v: Option<String>, default: bool| v.map(|v| v.trim() == "1").unwrap_or(default);
    if !flag(attr(e, "keyframe")?, true) || flag(attr(e, "outside")?, false) {
        return Ok(None);
    }
    let kind = if e.name().as_ref() == b"box" {
        "box"
    } else {
        "polygon"
    };
    let field = format!("track[{tid}].{kind}[frame={frame}].points");
    let points = if kind == "box" {
        let mut c = [0f64; 4];
        for (i, n) in ["xtl", "ytl", "xbr", "ybr"].iter().enumerate() {
            let v = attr(e, n)?.unwrap_or_default();
            c[i] = v
                .trim()
                .parse()
                .ok()
                .filter(|v: &f64| v.is_finite())
                .ok_or_else(|| {
                    TrafficError::invalid(field.clone(), format!("a number `{n}`"), v)
                })?;
        }
        vec![[c[0], c[1]], [c[2], c[1]], [c[2], c[3]], [c[0], c[3]]]
    } else {
        let text = attr(e, "points")?.unwrap_or_default();
        parse_points(&text)
            .ok_or_else(|| TrafficError::invalid(field.clone(), "points `x1,y1;x2,y2;...`", text))?
    };
    Ok(Some(Shape {
        kind,
        frame,
        points,
    }))
}

fn read_tracks(xml: &str) -> Result<Vec<Track>, TrafficError> {
    let mut reader = quick_xml::Reader::from_str(xml);
    let mut tracks = Vec::new();
    let mut current: Option<Track> = None;
    loop {
        match reader.read_event().map_err(xml_error)? {
            Event::Start(e) if e.name().as_ref() == b"track" => current = Some(track(&e, &tracks)?),
            // A self-closed `<track/>` has no shapes (and fails the keyframe count).
            Event::Empty(e) if e.name().as_ref() == b"track" => tracks.push(track(&e, &tracks)?),
            Event::Start(e) | Event::Empty(e)
                if matches!(e.name().as_ref(), b"polygon" | b"box") =>
            {
                if let Some(t) = current.as_mut() {
                    if let Some(s) = shape(&e, &t.id)? {
                        t.shapes.push(s);
                    }
                }
            }
            Event::End(e) if e.name().as_ref() == b"track" => {
                if let Some(t) = current.take() {
                    tracks.push(t);
                }
            }
            Event::Eof => break,
            _ => {}
        }
    }
    Ok(tracks)
}

fn track(e: &BytesStart, before: &[Track]) -> Result<Track, TrafficError> {
    Ok(Track {
        id: attr(e, "id")?.unwrap_or_else(|| before.len().to_string()),
        label: attr(e, "label")?.unwrap_or_default(),
        shapes: Vec::new(),
    })
}

/// Convert a CVAT for video 1.1 XML document into vehicle annotations for a
/// `width`×`height` video.
pub fn import_cvat(
    xml: &str,
    width: u32,
    height: u32,
    params: &CvatParams,
) -> Result<Vec<VehicleAnnotation>, TrafficError> {
    params.validate()?;
    let tracks = read_tracks(xml)?;
    let (w, h) = (width as f64, height as f64);
    let mut out = Vec::new();
    for t in tracks {
        if params.label.as_ref().is_some_and(|l| *l != t.label) {
            continue;
        }
        if t.shapes.len() < 3 {
            return Err(TrafficError::invalid(
                format!("track[{}].keyframes", t.id),
                "at least 3 visible keyframes (keyframe=\"1\", outside=\"0\")",
                t.shapes.len(),
            ));
        }
        let mut shapes = t.shapes;
        shapes.sort_by_key(|s| s.frame);
        let mut keyframes = Vec::with_capacity(shapes.len());
        for s in shapes {
            let field = format!("track[{}].{}[frame={}].points", t.id, s.kind, s.frame);
            if let Some(p) = s
                .points
                .iter()
                .find(|p| p[0] < 0.0 || p[1] < 0.0 || p[0] > w || p[1] > h)
            {
                return Err(TrafficError::invalid(
                    field,
                    format!("vertices inside the {width}×{height} frame"),
                    format!("({}, {})", p[0], p[1]),
                ));
            }
            if s.points.len() < 3 {
                return Err(TrafficError::invalid(
                    field,
                    "a polygon with at least 3 vertices",
                    s.points.len(),
                ));
            }
            let mask: Vec<Point> = s.points.iter().map(|p| [p[0] - 0.5, p[1] - 0.5]).collect();
            let (mut x0, mut y0, mut x1, mut y1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
            for p in &mask {
                (x0, y0, x1, y1) = (x0.min(p[0]), y0.min(p[1]), x1.max(p[0]), y1.max(p[1]));
            }
            let m = params.window_margin * (x1 - x0).max(y1 - y0);
            let window = Rect::new(
                (x0 - m).max(-0.5),
                (y0 - m).max(-0.5),
                (x1 + m).min(w - 0.5),
                (y1 + m).min(h - 0.5),
            );
            keyframes.push(Keyframe {
                frame: s.frame,
                window,
                mask,
            });
        }
        out.push(VehicleAnnotation {
            id: Some(format!("{}-{}", t.label, t.id)),
            lane: None,
            keyframes,
        });
    }
    if out.is_empty() {
        return Err(TrafficError::invalid(
            "tracks",
            match &params.label {
                Some(l) => format!("at least one <track> labelled `{l}`"),
                None => "at least one <track> (CVAT for video 1.1)".into(),
            },
            "none",
        ));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn doc(tracks: &str) -> String {
        format!(
            "<?xml version=\"1.0\" encoding=\"utf-8\"?>\n<annotations><version>1.1</version>\
             <meta><task><size>100</size></task></meta>{tracks}</annotations>"
        )
    }

    const CAR: &str = r#"<track id="7" label="car" source="manual">
        <polygon frame="10" keyframe="1" outside="0" occluded="0" points="10,10;30,10;30,20;10,20" z_order="0"></polygon>
        <polygon frame="11" keyframe="0" outside="0" occluded="0" points="11,10;31,10;31,20;11,20" z_order="0"></polygon>
        <polygon frame="20" keyframe="1" outside="0" occluded="0" points="20,10;40,10;40,20;20,20" z_order="0"></polygon>
        <box frame="30" keyframe="1" outside="0" occluded="0" xtl="30" ytl="10" xbr="50" ybr="20" z_order="0"></box>
        <polygon frame="31" keyframe="1" outside="1" occluded="0" points="30,10;50,10;50,20;30,20" z_order="0"></polygon>
      </track>"#;

    #[test]
    fn a_polygon_track_becomes_a_vehicle_with_its_keyframes() {
        let v = import_cvat(&doc(CAR), 64, 48, &CvatParams::default()).unwrap();
        assert_eq!(v.len(), 1);
        assert_eq!(v[0].id.as_deref(), Some("car-7"));
        let frames: Vec<u64> = v[0].keyframes.iter().map(|k| k.frame).collect();
        assert_eq!(frames, [10, 20, 30]);
        let k = &v[0].keyframes[0];
        assert_eq!(k.mask[0], [9.5, 9.5]);
        // 20 px wide: a 5 px margin, clipped at the frame edge.
        assert_eq!(k.window, Rect::new(4.5, 4.5, 34.5, 24.5));
        crate::annotation::validate_annotations(&v, 64, 48, 100).unwrap();
    }

    #[test]
    fn a_track_with_two_keyframes_is_refused_naming_the_track() {
        let two = CAR.replace(
            r#"<box frame="30" keyframe="1""#,
            r#"<box frame="30" keyframe="0""#,
        );
        match import_cvat(&doc(&two), 64, 48, &CvatParams::default()) {
            Err(TrafficError::InvalidInput { field, got, .. }) => {
                assert_eq!(field, "track[7].keyframes");
                assert_eq!(got, "2");
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn a_polygon_outside_the_frame_is_refused_naming_its_frame() {
        let out = CAR.replace("20,10;40,10;40,20;20,20", "20,10;70,10;70,20;20,20");
        match import_cvat(&doc(&out), 64, 48, &CvatParams::default()) {
            Err(TrafficError::InvalidInput { field, .. }) => {
                assert_eq!(field, "track[7].polygon[frame=20].points")
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn tracks_of_other_labels_are_skipped_and_none_left_is_an_error() {
        let p = CvatParams {
            label: Some("truck".into()),
            ..CvatParams::default()
        };
        assert!(matches!(
            import_cvat(&doc(CAR), 64, 48, &p),
            Err(TrafficError::InvalidInput { field, .. }) if field == "tracks"
        ));
        assert!(matches!(
            import_cvat("<annotations><track", 64, 48, &CvatParams::default()),
            Err(TrafficError::InvalidInput { .. })
        ));
    }
}
