//! The one plotters renderer every figure kind goes through, and the SVG
//! dash patterns added after it.

use super::*;

pub(super) const FONT: &str = "sans-serif";

/// Legend row height and column layout, px.
pub(super) const LEGEND_ROW: i32 = 18;

/// Renders panels laid out in `rows` × `cols` into one SVG figure, with one
/// legend for all of them in a strip below (never over the data).
pub fn render(
    name: &str,
    title: &str,
    panels: Vec<Panel>,
    rows: usize,
    cols: usize,
    warnings: Vec<String>,
) -> Result<Figure> {
    for (i, p) in panels.iter().enumerate() {
        p.x.validate(&format!("panels[{i}].x"))?;
        p.y.validate(&format!("panels[{i}].y"))?;
    }
    let entries: Vec<&Series> = panels
        .iter()
        .flat_map(|p| p.series.iter())
        .filter(|s| s.label.is_some())
        .collect();
    let longest = entries
        .iter()
        .filter_map(|s| s.label.as_ref())
        .map(|l| l.chars().count())
        .max()
        .unwrap_or(0);
    let legend_cols: usize = if longest > 54 { 1 } else { 2 };
    let mut svg = String::new();
    let mut infos = Vec::with_capacity(panels.len());
    {
        let root = SVGBackend::with_string(&mut svg, (WIDTH, HEIGHT)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_error)?;
        let root = root.titled(title, (FONT, 19)).map_err(plot_error)?;
        let (_, h) = root.dim_in_pixel();
        // Rows needed if every labelled series is drawn (an upper bound).
        let legend_rows = entries.len().div_ceil(legend_cols) as i32;
        let legend_h = if legend_rows == 0 {
            0
        } else {
            legend_rows * LEGEND_ROW + 10
        };
        let (top, bottom) = root.split_vertically(h as i32 - legend_h);
        let areas = top.split_evenly((rows.max(1), cols.max(1)));
        for (panel, area) in panels.iter().zip(areas.iter()) {
            infos.push(draw_panel_any(area, panel)?);
        }
        // Legend: the drawn, labelled series in order, column-major rows.
        let drawn: Vec<(&Series, &SeriesInfo)> = panels
            .iter()
            .zip(&infos)
            .flat_map(|(p, i)| p.series.iter().zip(i.series.iter()))
            .filter(|(_, i)| i.in_legend)
            .collect();
        let (w, _) = bottom.dim_in_pixel();
        let col_w = w as i32 / legend_cols as i32;
        for (k, (s, _)) in drawn.iter().enumerate() {
            let (r, c) = ((k / legend_cols) as i32, (k % legend_cols) as i32);
            let x = 70 + c * col_w;
            let y = 6 + r * LEGEND_ROW + LEGEND_ROW / 2;
            legend_entry(&bottom, s, (x, y))?;
        }
        root.present().map_err(plot_error)?;
    }
    let svg = add_dashes(&svg, &infos);
    if svg.contains("NaN") || svg.contains("inf\"") {
        return Err(Error::numerical(
            "plot rendering",
            format!("figure {name} contains a non-finite coordinate"),
        ));
    }
    Ok(Figure {
        name: name.to_string(),
        title: title.to_string(),
        svg,
        panels: infos,
        warnings,
    })
}

/// One legend entry: a 28 px sample of the line (or the marker, or a swatch)
/// and the label, at (x, y) px of the legend strip.
pub(super) fn legend_entry(area: &Area<'_>, s: &Series, (x, y): (i32, i32)) -> Result<()> {
    let colour = s.style.colour;
    match &s.shape {
        Shape::Line => {
            let style = ShapeStyle {
                color: colour.to_rgba(),
                filled: false,
                stroke_width: s.style.width,
            };
            area.draw(&PathElement::new(vec![(x, y), (x + 28, y)], style))
                .map_err(plot_error)?;
        }
        Shape::Markers { mark, size, filled } => {
            let style = ShapeStyle {
                color: colour.to_rgba(),
                filled: *filled,
                stroke_width: 1,
            };
            area.draw(&(EmptyElement::at((x + 14, y)) + marker(*mark, *size as i32, style)))
                .map_err(plot_error)?;
        }
        Shape::Area { opacity } => {
            let fill = colour.mix(opacity.clamp(0.0, 1.0)).filled();
            area.draw(&Rectangle::new([(x, y - 5), (x + 28, y + 5)], fill))
                .map_err(plot_error)?;
        }
    }
    let style = TextStyle::from((FONT, 12).into_font())
        .color(&RGBColor(0x10, 0x10, 0x10))
        .pos(Pos::new(HPos::Left, VPos::Center));
    area.draw(&Text::new(
        s.label.clone().unwrap_or_default(),
        (x + 36, y),
        style,
    ))
    .map_err(plot_error)?;
    Ok(())
}

pub(super) type Area<'a> = DrawingArea<SVGBackend<'a>, Shift>;

/// Margins and label areas of a panel, px (see `draw_panel`).
pub(super) const MARGIN: u32 = 8;
pub(super) const MARGIN_RIGHT: u32 = 18;
pub(super) const X_LABEL_AREA: u32 = 44;
pub(super) const Y_LABEL_AREA: u32 = 62;
pub(super) const CAPTION_H: u32 = 24;

pub(super) fn draw_panel_any(area: &Area<'_>, p: &Panel) -> Result<PanelInfo> {
    let mut adjusted;
    let mut p = p;
    if p.equal_aspect && !p.x.log && !p.y.log {
        let (w, h) = area.dim_in_pixel();
        let pw = w
            .saturating_sub(MARGIN + MARGIN_RIGHT + Y_LABEL_AREA)
            .max(10) as f64;
        let caption = if p.caption.is_some() { CAPTION_H } else { 0 };
        let ph = h
            .saturating_sub(2 * MARGIN + X_LABEL_AREA + caption)
            .max(10) as f64;
        let (sx, sy) = (p.x.range[1] - p.x.range[0], p.y.range[1] - p.y.range[0]);
        adjusted = p.clone();
        if sx / pw > sy / ph {
            let extra = (sx / pw * ph - sy) / 2.0;
            adjusted.y.range = [p.y.range[0] - extra, p.y.range[1] + extra];
        } else {
            let extra = (sy / ph * pw - sx) / 2.0;
            adjusted.x.range = [p.x.range[0] - extra, p.x.range[1] + extra];
        }
        p = &adjusted;
    }
    let (xa, xb) = (p.x.range[0], p.x.range[1]);
    let (ya, yb) = (p.y.range[0], p.y.range[1]);
    match (p.x.log, p.y.log) {
        (false, false) => draw_panel(area, p, xa..xb, ya..yb),
        (true, false) => draw_panel(area, p, (xa..xb).log_scale(), ya..yb),
        (false, true) => draw_panel(area, p, xa..xb, (ya..yb).log_scale()),
        (true, true) => draw_panel(area, p, (xa..xb).log_scale(), (ya..yb).log_scale()),
    }
}

/// Draws one panel on `area` with the coordinate ranges `xr`, `yr` (linear
/// or log, built from the panel's axes): the mesh, each series clipped to
/// the axes, the notes inside them. Returns what was drawn.
pub(super) fn draw_panel<XR, YR, X, Y>(
    area: &Area<'_>,
    p: &Panel,
    xr: XR,
    yr: YR,
) -> Result<PanelInfo>
where
    XR: plotters::coord::ranged1d::AsRangedCoord<CoordDescType = X, Value = f64>,
    YR: plotters::coord::ranged1d::AsRangedCoord<CoordDescType = Y, Value = f64>,
    X: Ranged<ValueType = f64> + ValueFormatter<f64>,
    Y: Ranged<ValueType = f64> + ValueFormatter<f64>,
{
    let mut builder = ChartBuilder::on(area);
    builder
        .margin(MARGIN)
        .margin_right(MARGIN_RIGHT)
        .x_label_area_size(X_LABEL_AREA)
        .y_label_area_size(Y_LABEL_AREA);
    if let Some(c) = &p.caption {
        builder.caption(c, (FONT, 15));
    }
    let mut chart = builder.build_cartesian_2d(xr, yr).map_err(plot_error)?;
    let xfmt = |v: &f64| if p.x.log { log_tick(*v) } else { lin_tick(*v) };
    let yfmt = |v: &f64| if p.y.log { log_tick(*v) } else { lin_tick(*v) };
    chart
        .configure_mesh()
        .x_desc(p.x.label.as_str())
        .y_desc(p.y.label.as_str())
        .x_label_formatter(&xfmt)
        .y_label_formatter(&yfmt)
        .label_style((FONT, 13))
        .axis_desc_style((FONT, 14))
        .light_line_style(RGBColor(0xEE, 0xEE, 0xEE))
        .bold_line_style(RGBColor(0xD8, 0xD8, 0xD8))
        .x_labels(8)
        .y_labels(8)
        .draw()
        .map_err(plot_error)?;

    let mut infos = Vec::with_capacity(p.series.len());
    for s in &p.series {
        let (info, drew) = match &s.shape {
            Shape::Line => draw_line(&mut chart, p, s)?,
            Shape::Markers { mark, size, filled } => {
                draw_markers(&mut chart, p, s, *mark, *size, *filled)?
            }
            Shape::Area { opacity } => draw_area(&mut chart, p, s, *opacity)?,
        };
        let in_legend = drew && s.label.is_some();
        infos.push(SeriesInfo { in_legend, ..info });
    }
    draw_notes(&mut chart, p)?;
    Ok(PanelInfo {
        x_label: p.x.label.clone(),
        y_label: p.y.label.clone(),
        x_range: p.x.range,
        y_range: p.y.range,
        x_log: p.x.log,
        y_log: p.y.log,
        series: infos,
    })
}

/// A panel's chart with f64 coordinates on both axes.
pub(super) type Chart<'a, 'b, X, Y> = ChartContext<'a, SVGBackend<'b>, Cartesian2d<X, Y>>;

/// A line series: clipped to the axes, consecutive points on the same pixel
/// dropped. Returns its description and whether anything was drawn.
fn draw_line<X, Y>(
    chart: &mut Chart<'_, '_, X, Y>,
    p: &Panel,
    s: &Series,
) -> Result<(SeriesInfo, bool)>
where
    X: Ranged<ValueType = f64> + ValueFormatter<f64>,
    Y: Ranged<ValueType = f64> + ValueFormatter<f64>,
{
    let colour = s.style.colour;
    let line_style = ShapeStyle {
        color: colour.to_rgba(),
        filled: false,
        stroke_width: s.style.width,
    };
    let (pieces, bad) = clip_polyline(&s.points, &p.x, &p.y);
    // Consecutive points on the same pixel add nothing.
    let pieces: Vec<Vec<(f64, f64)>> = pieces
        .into_iter()
        .map(|pc| {
            let last = pc.len() - 1;
            let mut prev: Option<(i32, i32)> = None;
            pc.into_iter()
                .enumerate()
                .filter(|&(k, pt)| {
                    let px = chart.backend_coord(&pt);
                    let keep = prev != Some(px) || k == last;
                    prev = Some(px);
                    keep
                })
                .map(|(_, pt)| pt)
                .collect::<Vec<_>>()
        })
        .filter(|pc| pc.len() >= 2)
        .collect();
    let n: usize = pieces.iter().map(Vec::len).sum();
    let b = bounds(pieces.iter().flatten().copied());
    let segments = pieces.len();
    let drew = if pieces.is_empty() {
        false
    } else {
        chart
            .draw_series(
                pieces
                    .into_iter()
                    .map(|pc| PathElement::new(pc, line_style)),
            )
            .map_err(plot_error)?;
        true
    };
    let info = SeriesInfo {
        label: s.label.clone().unwrap_or_default(),
        kind: SeriesKind::Line,
        mark: None,
        colour: hex(colour),
        dash: s.style.dash.clone(),
        points: n,
        segments,
        non_finite: bad,
        bounds: b,
        in_legend: false,
    };
    Ok((info, drew))
}

/// A marker series (`mark` of half-size `size` px, `filled` or not): the
/// points inside the axes. Returns its description and whether anything was
/// drawn.
fn draw_markers<X, Y>(
    chart: &mut Chart<'_, '_, X, Y>,
    p: &Panel,
    s: &Series,
    mark: Mark,
    size: u32,
    filled: bool,
) -> Result<(SeriesInfo, bool)>
where
    X: Ranged<ValueType = f64> + ValueFormatter<f64>,
    Y: Ranged<ValueType = f64> + ValueFormatter<f64>,
{
    let colour = s.style.colour;
    let (pts, bad) = clip_points(&s.points, &p.x, &p.y);
    let style = ShapeStyle {
        color: colour.to_rgba(),
        filled,
        stroke_width: 1,
    };
    let size = size as i32;
    let b = bounds(pts.iter().copied());
    let n = pts.len();
    let drew = if pts.is_empty() {
        false
    } else {
        chart
            .draw_series(
                pts.into_iter()
                    .map(|pt| EmptyElement::at(pt) + marker(mark, size, style)),
            )
            .map_err(plot_error)?;
        true
    };
    let info = SeriesInfo {
        label: s.label.clone().unwrap_or_default(),
        kind: SeriesKind::Markers,
        mark: Some(mark),
        colour: hex(colour),
        dash: None,
        points: n,
        segments: 0,
        non_finite: bad,
        bounds: b,
        in_legend: false,
    };
    Ok((info, drew))
}

/// A filled area (`opacity` in [0, 1]): the polygon clipped to the axes.
/// Returns its description and whether anything was drawn.
fn draw_area<X, Y>(
    chart: &mut Chart<'_, '_, X, Y>,
    p: &Panel,
    s: &Series,
    opacity: f64,
) -> Result<(SeriesInfo, bool)>
where
    X: Ranged<ValueType = f64> + ValueFormatter<f64>,
    Y: Ranged<ValueType = f64> + ValueFormatter<f64>,
{
    let colour = s.style.colour;
    let (poly, bad) = clip_polygon(&s.points, &p.x, &p.y);
    let fill = colour.mix(opacity.clamp(0.0, 1.0)).filled();
    let b = bounds(poly.iter().copied());
    let n = poly.len();
    let drew = if poly.len() < 3 {
        false
    } else {
        chart
            .draw_series(std::iter::once(Polygon::new(poly, fill)))
            .map_err(plot_error)?;
        true
    };
    let info = SeriesInfo {
        label: s.label.clone().unwrap_or_default(),
        kind: SeriesKind::Area,
        mark: None,
        colour: hex(colour),
        dash: None,
        points: n,
        segments: usize::from(drew),
        non_finite: bad,
        bounds: b,
        in_legend: false,
    };
    Ok((info, drew))
}

/// The panel's notes whose anchors lie inside its axes.
fn draw_notes<X, Y>(chart: &mut Chart<'_, '_, X, Y>, p: &Panel) -> Result<()>
where
    X: Ranged<ValueType = f64> + ValueFormatter<f64>,
    Y: Ranged<ValueType = f64> + ValueFormatter<f64>,
{
    for n in &p.notes {
        let inside = n.at.0 >= p.x.range[0]
            && n.at.0 <= p.x.range[1]
            && n.at.1 >= p.y.range[0]
            && n.at.1 <= p.y.range[1]
            && n.at.0.is_finite()
            && n.at.1.is_finite();
        if !inside {
            continue;
        }
        let pos = if n.anchor_right {
            Pos::new(HPos::Right, VPos::Center)
        } else {
            Pos::new(HPos::Left, VPos::Center)
        };
        let style = TextStyle::from((FONT, 12).into_font())
            .color(&RGBColor(0x20, 0x20, 0x20))
            .pos(pos);
        chart
            .draw_series(std::iter::once(
                EmptyElement::at(n.at) + Text::new(n.text.clone(), n.offset, style),
            ))
            .map_err(plot_error)?;
    }
    Ok(())
}

/// A marker in px around its anchor.
pub(super) fn marker<DB: DrawingBackend>(
    mark: Mark,
    s: i32,
    style: ShapeStyle,
) -> DynElement<'static, DB, (i32, i32)> {
    match mark {
        Mark::Circle => Circle::new((0, 0), s as u32, style).into_dyn(),
        Mark::Square => Rectangle::new([(-s, -s), (s, s)], style).into_dyn(),
        Mark::Triangle => {
            Polygon::new(vec![(0, -s - 1), (s + 1, s), (-s - 1, s)], style).into_dyn()
        }
        Mark::Diamond => Polygon::new(
            vec![(0, -s - 1), (s + 1, 0), (0, s + 1), (-s - 1, 0)],
            style,
        )
        .into_dyn(),
    }
}

/// Adds `stroke-dasharray` to the polylines of dashed series (found by
/// their unique colour).
pub(super) fn add_dashes(svg: &str, panels: &[PanelInfo]) -> String {
    let dashed: Vec<(String, String)> = panels
        .iter()
        .flat_map(|p| p.series.iter())
        .filter_map(|s| {
            s.dash
                .as_ref()
                .map(|d| (format!("stroke=\"{}\"", s.colour), d.clone()))
        })
        .collect();
    if dashed.is_empty() {
        return svg.to_string();
    }
    let mut out = String::with_capacity(svg.len() + 1024);
    for line in svg.lines() {
        if line.starts_with("<polyline") {
            if let Some((key, d)) = dashed.iter().find(|(k, _)| line.contains(k.as_str())) {
                let with = format!("{key} stroke-dasharray=\"{d}\"");
                let _ = writeln!(out, "{}", line.replacen(key.as_str(), &with, 1));
                continue;
            }
        }
        let _ = writeln!(out, "{line}");
    }
    out
}
