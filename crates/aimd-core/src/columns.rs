//! Views of per-agent, per-resource matrices stored one contiguous column per resource.
//!
//! Every `(n agents x m resources)` quantity in the engine (demand, average, gradient,
//! optimum) is stored column-major: resource `j` occupies `data[j*n .. (j+1)*n]`. A
//! [`Columns`] view selects a block of agents from such a matrix without copying.

use std::ops::Range;

/// A read-only block of agents from a column-major `(rows x m)` matrix.
#[derive(Debug, Clone, Copy)]
pub struct Columns<'a> {
    data: &'a [f64],
    stride: usize,
    start: usize,
    len: usize,
    m: usize,
}

impl<'a> Columns<'a> {
    /// Views a whole column-major matrix with `rows` rows; `data.len()` must be a
    /// multiple of `rows` (an empty matrix has zero columns).
    ///
    /// ```
    /// # use aimd_core::Columns;
    /// let data = [1.0, 2.0, 3.0, 10.0, 20.0, 30.0]; // 3 agents, 2 resources
    /// let x = Columns::new(&data, 3);
    /// assert_eq!(x.column(1), &[10.0, 20.0, 30.0]);
    /// assert_eq!(x.block(1..3).column(0), &[2.0, 3.0]);
    /// assert_eq!(x.get(2, 1), 30.0);
    /// ```
    pub fn new(data: &'a [f64], rows: usize) -> Self {
        let m = data.len().checked_div(rows).unwrap_or(0);
        assert_eq!(m * rows, data.len(), "matrix data is not rows x m");
        Self {
            data,
            stride: rows,
            start: 0,
            len: rows,
            m,
        }
    }

    /// Number of agents (rows) in the view.
    pub fn rows(&self) -> usize {
        self.len
    }

    /// Number of resources (columns).
    pub fn n_columns(&self) -> usize {
        self.m
    }

    /// The values of resource `j` for the agents in the view.
    pub fn column(&self, j: usize) -> &'a [f64] {
        let s = j * self.stride + self.start;
        &self.data[s..s + self.len]
    }

    /// The value for row `i` (relative to the view) and resource `j`.
    pub fn get(&self, i: usize, j: usize) -> f64 {
        self.column(j)[i]
    }

    /// A sub-block of rows (relative to this view).
    pub fn block(&self, rows: Range<usize>) -> Columns<'a> {
        assert!(rows.start <= rows.end && rows.end <= self.len, "row block out of range");
        Columns {
            data: self.data,
            stride: self.stride,
            start: self.start + rows.start,
            len: rows.end - rows.start,
            m: self.m,
        }
    }
}

/// A contiguous, writable column-major `(rows x m)` block: column `j` is
/// `data[j*rows .. (j+1)*rows]`.
#[derive(Debug)]
pub struct ColumnsMut<'a> {
    data: &'a mut [f64],
    rows: usize,
}

impl<'a> ColumnsMut<'a> {
    /// Wraps a buffer of `rows * m` values.
    pub fn new(data: &'a mut [f64], rows: usize) -> Self {
        if rows > 0 {
            assert_eq!(data.len() % rows, 0, "output buffer is not rows x m");
        }
        Self { data, rows }
    }

    /// Number of rows.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Number of columns.
    pub fn n_columns(&self) -> usize {
        self.data.len().checked_div(self.rows).unwrap_or(0)
    }

    /// Writable column `j`.
    pub fn column_mut(&mut self, j: usize) -> &mut [f64] {
        let r = self.rows;
        &mut self.data[j * r..(j + 1) * r]
    }

    /// The whole buffer, column-major.
    pub fn as_mut_slice(&mut self) -> &mut [f64] {
        self.data
    }

    /// Sets entry `(i, j)`.
    pub fn set(&mut self, i: usize, j: usize, v: f64) {
        self.data[j * self.rows + i] = v;
    }
}
