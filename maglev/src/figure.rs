//! A figure as data: panels of line charts on a grid, with their titles,
//! axes and legends. A rig's design or tuning tools say what to draw in
//! these terms; the supervisor renders any figure into a PNG, so no rig
//! needs a plotting library and no renderer knows a rig.

/// A colour, red, green, blue.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Rgb(pub u8, pub u8, pub u8);

impl Rgb {
    /// Halfway to white: a lighter shade of the same colour.
    pub fn lighter(self) -> Rgb {
        let half = |v: u8| v + (255 - v) / 2;
        Rgb(half(self.0), half(self.1), half(self.2))
    }
}

/// Colours of the series, in order (the Tableau 10 palette: distinct for
/// most colour vision, and legible on white).
pub const PALETTE: [Rgb; 8] = [
    Rgb(31, 119, 180),
    Rgb(255, 127, 14),
    Rgb(44, 160, 44),
    Rgb(214, 39, 40),
    Rgb(148, 103, 189),
    Rgb(140, 86, 75),
    Rgb(227, 119, 194),
    Rgb(23, 190, 207),
];

/// The `i`-th colour of [`PALETTE`], cycling.
pub fn colour(i: usize) -> Rgb {
    PALETTE[i % PALETTE.len()]
}

/// Where in a panel its legend goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Corner {
    UpperLeft,
    UpperRight,
    LowerLeft,
    LowerRight,
}

/// One line chart: its title, axis names, whether an axis is log10, where
/// its legend goes (none by default), and its lines.
#[derive(Debug, Clone, PartialEq)]
pub struct Panel {
    pub title: String,
    pub x_desc: String,
    pub y_desc: String,
    pub x_log: bool,
    pub y_log: bool,
    pub legend: Option<Corner>,
    pub lines: Vec<Line>,
}

impl Panel {
    /// Linear axes, no legend, no lines.
    pub fn new(
        title: impl Into<String>,
        x_desc: impl Into<String>,
        y_desc: impl Into<String>,
    ) -> Self {
        Panel {
            title: title.into(),
            x_desc: x_desc.into(),
            y_desc: y_desc.into(),
            x_log: false,
            y_log: false,
            legend: None,
            lines: Vec::new(),
        }
    }

    pub fn log_x(mut self) -> Self {
        self.x_log = true;
        self
    }

    pub fn log_y(mut self) -> Self {
        self.y_log = true;
        self
    }

    /// A legend of the labelled lines at `corner`.
    pub fn legend(mut self, corner: Corner) -> Self {
        self.legend = Some(corner);
        self
    }

    pub fn lines(mut self, lines: Vec<Line>) -> Self {
        self.lines = lines;
        self
    }
}

/// One line of a [`Panel`].
#[derive(Debug, Clone, PartialEq)]
pub struct Line {
    /// Its legend entry; `None` draws the line without one, so that several
    /// lines (e.g. all singular values of one controller) share an entry.
    pub label: Option<String>,
    pub points: Vec<(f64, f64)>,
    pub colour: Rgb,
    pub dashed: bool,
}

impl Line {
    /// A solid line with a legend entry.
    pub fn new(label: impl Into<String>, points: Vec<(f64, f64)>, colour: Rgb) -> Self {
        Line {
            label: Some(label.into()),
            points,
            colour,
            dashed: false,
        }
    }

    /// A solid line without a legend entry.
    pub fn unlabelled(points: Vec<(f64, f64)>, colour: Rgb) -> Self {
        Line {
            label: None,
            points,
            colour,
            dashed: false,
        }
    }

    pub fn dashed(mut self) -> Self {
        self.dashed = true;
        self
    }
}

/// One cell of a [`Figure`]'s grid.
#[derive(Debug, Clone, PartialEq)]
pub enum Cell {
    Panel(Panel),
    /// Panels one above the other, sharing the cell evenly.
    Stacked(Vec<Panel>),
    /// A title alone, where there is nothing to draw.
    Note(String),
}

/// Cells on a grid of `columns`, filled row by row, in a PNG of `width`
/// by `height` pixels.
#[derive(Debug, Clone, PartialEq)]
pub struct Figure {
    pub width: u32,
    pub height: u32,
    pub columns: usize,
    pub cells: Vec<Cell>,
}

impl Figure {
    /// The rows its cells fill.
    pub fn rows(&self) -> usize {
        self.cells.len().div_ceil(self.columns.max(1))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lighter_is_halfway_to_white_and_rows_round_up() {
        assert_eq!(Rgb(0, 254, 255).lighter(), Rgb(127, 254, 255));
        let f = Figure {
            width: 10,
            height: 10,
            columns: 2,
            cells: vec![Cell::Note("a".into()); 3],
        };
        assert_eq!(f.rows(), 2);
        assert_eq!(colour(9), PALETTE[1]);
    }
}
