"""The paper's studies: grids, cases, parallel executor, row store, findings, figures, report."""
