# bench: added with the LH issue
