"""Online control pieces around the synthesised law: reference prefilter and fallback law."""
