"""Search strategies over sensor placements, all behind :class:`strategies.base.Strategy`."""

from .base import Budget, BudgetExhausted, SearchContext, SearchResult, Strategy

__all__ = ["Strategy", "SearchContext", "SearchResult", "Budget", "BudgetExhausted"]
