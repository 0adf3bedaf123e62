"""`framewright label`: mark a recording's frames by hand, so a site's data can be scored."""
