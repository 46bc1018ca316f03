//! Query rows gathered into a `Vec` for the rayon passes of the systems.

/// The items of `rows` (a query's iterator) in a `Vec`, in iteration order. By `for_each`, not
/// `collect`: bevy's query iterator folds over whole tables at a time, and `collect` would call
/// its `next()`, which checks the table cursor on every row, per item. These gathers run on
/// one thread while the others wait, once or twice per system and tick.
pub fn gather<I: Iterator>(rows: I) -> Vec<I::Item> {
    let mut out = Vec::new();
    gather_into(rows, &mut out);
    out
}

/// [`gather`], appending to `out`.
pub fn gather_into<I: Iterator>(rows: I, out: &mut Vec<I::Item>) {
    out.reserve(rows.size_hint().0);
    rows.for_each(|row| out.push(row));
}

#[cfg(test)]
mod tests {
    use super::*;
    use bevy_ecs::prelude::*;

    #[derive(Component)]
    struct Index(u32);

    #[test]
    fn gathered_rows_are_the_query_rows_in_order() {
        let mut world = World::new();
        for i in 0..100 {
            world.spawn(Index(i));
        }
        // Two tables' worth of rows: the gather runs across a table boundary.
        #[derive(Component)]
        struct Tag;
        for i in 100..150 {
            world.spawn((Index(i), Tag));
        }
        let mut query = world.query::<&Index>();
        let collected: Vec<u32> = query.iter(&world).map(|r| r.0).collect();
        let gathered: Vec<u32> = gather(query.iter(&world)).iter().map(|r| r.0).collect();
        assert_eq!(gathered, collected);
        assert_eq!(gathered.len(), 150, "every row once");
    }
}
