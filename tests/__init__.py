"""GaitSpan's tests, one folder per package of src/gaitspan. Each folder is a package, so that files of the
same name in two folders import apart (pytest's default import mode)."""
