"""A project of material files, as the linter sees it: configuration found by
walking up from each file (config), the files a directory holds (walk),
inline suppressions (suppress), the content-hash cache of findings (cache),
and the fixes findings carry (fixes)."""
